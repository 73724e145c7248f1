"""The gear-train model: parameters, gear data, stiffness, clearance, equations of motion."""
