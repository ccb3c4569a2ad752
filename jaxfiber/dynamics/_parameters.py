r"""The fittable parameters of a flexible fiber: names, units, short aliases, scene keys and the term each one sets.

A bead-chain fiber has three elastic terms, `"stretch"`, `"bend"` and `"twist"` (energy classes `Stretch`, `Bend`,
`Twist`), each with one stiffness: $k_s$ (force/length), $k_b$ and $k_t$ (force·length). They are given either
directly or through the material's moduli $E$ and $G$ (force/length²) by the PSM relations of
`jaxfiber.dynamics._psm` (`PSM_FACTORS`; docs/physics.md §1.2): $E$ sets $k_s$ and $k_b$, $G$ sets $k_t$.

Besides elasticity, the loads on chosen beads (`BeadLoads`, the scene's `[loads]`) have one parameter, their
magnitude: `load_scale` $s_F$ (dimensionless) multiplies every load force (force) and torque (force·length) as
given, so the fit starts from $s_F = 1$ and the fitted scene holds $s_F$ times the scene's `loads.force` and
`loads.torque` (their directions and time profile unchanged).
Host-side tables only (no JAX); the fit, the scene layer and the files read them.
"""

from __future__ import annotations

ELASTIC_TERMS = ("stretch", "bend", "twist")
"""Names of the elastic energy terms, in the order the fit's log-stiffness vector uses."""

PARAMETERS = {
    "stretch_stiffness": ("force/length", "k_s", "fiber.stretch_stiffness"),
    "bend_stiffness": ("force·length", "k_b", "fiber.bend_stiffness"),
    "twist_stiffness": ("force·length", "k_t", "fiber.twist_stiffness"),
    "youngs_modulus": ("force/length²", "E", "fiber.youngs_modulus"),
    "shear_modulus": ("force/length²", "G", "fiber.shear_modulus"),
    "load_scale": ("1", "s_F", "loads.force"),
}
"""Fittable parameters: name → (unit, short alias, scene key; `load_scale` also scales `loads.torque`)."""

ALIASES = {short: name for name, (_, short, _) in PARAMETERS.items()}
ALIASES.update({"ks": "stretch_stiffness", "kb": "bend_stiffness", "kt": "twist_stiffness", "load": "load_scale"})
"""Other names of the parameters (`"k_b"`, `"kb"`, `"E"`, `"s_F"`, …) → canonical name."""

STIFFNESS_TERM = {"stretch_stiffness": "stretch", "bend_stiffness": "bend", "twist_stiffness": "twist"}
"""Stiffness parameter → the elastic term whose constant it is."""

MODULUS_TERMS = {"youngs_modulus": ("stretch", "bend"), "shear_modulus": ("twist",)}
"""Modulus parameter → the elastic terms it sets through the PSM relations."""

STIFFNESS_KEY = {term: PARAMETERS[name][2] for name, term in STIFFNESS_TERM.items()}
"""Elastic term → the scene key of its stiffness (`"bend"` → `"fiber.bend_stiffness"`)."""

EFFECT_KEY = {term: f"effects.{term}" for term in ELASTIC_TERMS}
"""Elastic term → the scene key that switches it on (`"bend"` → `"effects.bend"`)."""

LOAD_PARAMETER = "load_scale"
"""The parameter that scales the loads on chosen beads."""

LOAD_TERM = "loads"
"""Name of the loads in a model (`BeadLoads.name`) and in the fit's vector of log-parameters, after the elastic
terms."""

LOAD_KEYS = ("loads.force", "loads.torque")
"""Scene keys that `load_scale` multiplies."""
