"""World models of paper section 3.1: pixel space (eq. 1, 3) and latent space F (eq. 2)."""
