//! The simulated plant: reduced (V-HEnRE) and high-fidelity hydraulic backhoe with switchable effects, soil, and the open-loop batch runner.
