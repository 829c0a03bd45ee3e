"""Studies built on the model: the paper's figures and findings, damping optimisation."""
