//! System tests: start real service processes, inject faults, and the purpose-built misbehaving helper processes.
