//! The backhoe: machine file, task/joint/cylinder-space kinematics, constrained inverse kinematics and rigid-body dynamics (thesis Ch. 3, App. A–B).
