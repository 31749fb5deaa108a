"""An admittance loop around the position servos (``EnvConfig.admittance``): at every physics step
the commanded tip pose yields to the contact wrench like a spring-damper about the shaft tip.

The offset x_c = (translation m, rotation vector rad), world frame at the tip, follows
D x_c' = W − K x_c, W the contact force on the shaft and its moment about the tip; the servos get
the policy's targets plus the joint offset J⁺ x_c. This is what a compliant wrist or a force-controlled
cell does about a remote centre of compliance: a lateral push moves the tip sideways, a moment turns
the shaft about its tip, so a chamfer or a misaligned bore guides the shaft instead of jamming it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_assembly.env import kinematics
from mjx_assembly.env.config import EnvConfig


def contact_wrench_at_tip(cfrc_ext: jax.Array, com: jax.Array, tip: jax.Array) -> jax.Array:
    """World-frame (force, moment about ``tip``) of the contacts on the shaft, from MuJoCo's
    ``cfrc_ext`` row of the shaft body ((torque, force) about the subtree centre of mass ``com``)."""
    torque, force = cfrc_ext[:3], cfrc_ext[3:]
    return jnp.concatenate([force, torque + jnp.cross(com - tip, force)])


def joint_map(qpos: jax.Array, damping: float) -> jax.Array:
    """[6, 6] damped least-squares map from a tip offset (world twist) to joint offsets at ``qpos``."""
    jac = kinematics.tip_jacobian(qpos)
    return jnp.linalg.solve(jac.T @ jac + damping * jnp.eye(6, dtype=jac.dtype), jac.T)


def make_update(config: EnvConfig):
    """``update(x_c, wrench) -> x_c`` one physics step of the admittance (explicit Euler)."""
    k_t, k_r = config.admittance_stiffness
    d_t, d_r = config.admittance_damping
    stiffness = jnp.asarray([k_t] * 3 + [k_r] * 3, jnp.float32)
    damping = jnp.asarray([d_t] * 3 + [d_r] * 3, jnp.float32)
    dt = config.physics_dt

    def update(x_c: jax.Array, wrench: jax.Array) -> jax.Array:
        return x_c + dt * (wrench - stiffness * x_c) / damping

    return update
