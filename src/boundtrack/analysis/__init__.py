"""What a run or a setting is worth: metrics (Table 2), the torque certificate of
Eqs. (15)-(16), gain design and Proposition 1."""
