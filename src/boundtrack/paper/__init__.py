"""The paper's 2-DOF study: its setting, Table 2 and Figs. 1-5."""
