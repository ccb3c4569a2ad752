r"""The elastic parameters of a flexible fiber: names, units, short aliases, scene keys and the term each one sets.

A bead-chain fiber has three elastic terms, `"stretch"`, `"bend"` and `"twist"` (energy classes `Stretch`, `Bend`,
`Twist`), each with one stiffness: $k_s$ (force/length), $k_b$ and $k_t$ (force·length). They are given either
directly or through the material's moduli $E$ and $G$ (force/length²) by the PSM relations of
`jaxfiber.dynamics._psm` (`PSM_FACTORS`; docs/physics.md §1.2): $E$ sets $k_s$ and $k_b$, $G$ sets $k_t$.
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
}
"""Elastic parameters: name → (unit, short alias, scene key)."""

ALIASES = {short: name for name, (_, short, _) in PARAMETERS.items()}
ALIASES.update({"ks": "stretch_stiffness", "kb": "bend_stiffness", "kt": "twist_stiffness"})
"""Other names of the parameters (`"k_b"`, `"kb"`, `"E"`, …) → canonical name."""

STIFFNESS_TERM = {"stretch_stiffness": "stretch", "bend_stiffness": "bend", "twist_stiffness": "twist"}
"""Stiffness parameter → the elastic term whose constant it is."""

MODULUS_TERMS = {"youngs_modulus": ("stretch", "bend"), "shear_modulus": ("twist",)}
"""Modulus parameter → the elastic terms it sets through the PSM relations."""

STIFFNESS_KEY = {term: PARAMETERS[name][2] for name, term in STIFFNESS_TERM.items()}
"""Elastic term → the scene key of its stiffness (`"bend"` → `"fiber.bend_stiffness"`)."""

EFFECT_KEY = {term: f"effects.{term}" for term in ELASTIC_TERMS}
"""Elastic term → the scene key that switches it on (`"bend"` → `"effects.bend"`)."""
