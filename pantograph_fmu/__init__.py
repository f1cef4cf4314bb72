"""The 3-DOF lumped pantograph, its FMI 2.0 co-simulation FMU, receptance and identification."""
