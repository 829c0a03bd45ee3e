"""The paper's vehicle-track model: beam modes, assembly, modes, response, state space."""
