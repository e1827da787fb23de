//! The haptic interface service: device backends (scripted, simulated operator, UDP bridge), device↔task mapping, passivity on the human port.
