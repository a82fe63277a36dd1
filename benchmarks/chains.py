"""Serial-chain URDFs of n revolute joints, for the per-step cost against the number of joints.

Each link is a uniform rod (mass, centre of mass and inertia of a solid cylinder) hanging from the
previous one; joint axes cycle through z, y, x so the chain moves in 3-D and no two neighbouring
axes are parallel by construction. Every joint has an effort limit and viscous damping, so the
chain loads like any arm boundtrack accepts.
"""

from __future__ import annotations

from pathlib import Path

from boundtrack._io import write_text_atomic

AXES = ("0 0 1", "0 1 0", "1 0 0")


def chain_urdf(n: int, *, total_length: float = 1.2, total_mass: float = 12.0) -> str:
    """URDF text of an ``n``-joint serial chain [m, kg]; links shrink towards the tip."""
    if n < 1:
        raise ValueError(f"a chain needs at least one joint, got n = {n}")
    weights = [1.0 - 0.5 * i / max(n - 1, 1) for i in range(n)]
    scale = sum(weights)
    lines = [f'<robot name="chain_{n}">', '  <link name="base_link"/>']
    parent = "base_link"
    offset = 0.0
    for i, w in enumerate(weights):
        length = total_length * w / scale  # [m]
        mass = total_mass * w / scale  # [kg]
        radius = 0.02 + 0.02 * w  # [m]
        ixx = mass * (3.0 * radius**2 + length**2) / 12.0  # rod about its centre [kg.m^2]
        izz = 0.5 * mass * radius**2
        effort = 20.0 + 180.0 * w  # [N.m]
        link = f"link{i + 1}"
        lines += [
            f'  <joint name="joint{i + 1}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{link}"/>',
            f'    <origin xyz="0 0 {offset:.6g}" rpy="0 0 0"/>',
            f'    <axis xyz="{AXES[i % 3]}"/>',
            f'    <limit lower="-3.14159" upper="3.14159" effort="{effort:.6g}" velocity="5"/>',
            '    <dynamics damping="0.1" friction="0"/>',
            "  </joint>",
            f'  <link name="{link}">',
            "    <inertial>",
            f'      <origin xyz="0 0 {length / 2:.6g}" rpy="0 0 0"/>',
            f'      <mass value="{mass:.6g}"/>',
            f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{ixx:.6g}" iyz="0" '
            f'izz="{izz:.6g}"/>',
            "    </inertial>",
            "  </link>",
        ]
        parent = link
        offset = length
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_chain(folder: Path, n: int) -> Path:
    """Write ``chain_<n>.urdf`` into ``folder``; return its path."""
    return write_text_atomic(Path(folder) / f"chain_{n}.urdf", chain_urdf(n))
