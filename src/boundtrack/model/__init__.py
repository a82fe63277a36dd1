"""The arm: URDF loading and checks, the catalog of named arms, the dynamics terms of Eq. (1)."""
