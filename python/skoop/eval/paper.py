"""The paper's published numbers (SKooP, Tables I-V; 5 seeds, 8192 envs,
Isaac Gym), for ``skoop report --paper`` to set beside ours. Strings as
printed there (mean ± std), keyed by our variant names and our metric names.
"""

from __future__ import annotations

#: Table I, push door (% mean ± std): SR right / left, SI, OOD SR right / left, OOD SI
PUSH_DOOR = {
    "ppo": ("70.01 ± 6.65", "0.00 ± 0.00", "199.99 ± 0.02", "42.27 ± 7.65", "0.01 ± 0.02", "199.94 ± 0.12"),
    "ppo-eqic": ("39.65 ± 5.07", "39.12 ± 6.31", "13.82 ± 6.88", "21.43 ± 4.44", "21.72 ± 4.10", "17.68 ± 13.44"),
    "skoop-nosym-nopred": (
        "84.18 ± 4.31",
        "0.02 ± 0.02",
        "199.91 ± 0.10",
        "45.95 ± 6.56",
        "0.02 ± 0.02",
        "199.82 ± 0.16",
    ),
    "skoop-nosym": ("83.36 ± 3.86", "0.05 ± 0.02", "199.74 ± 0.09", "41.23 ± 4.84", "0.01 ± 0.01", "199.89 ± 0.08"),
    "skoop-nopred": ("74.37 ± 12.88", "68.45 ± 11.32", "8.03 ± 6.89", "44.94 ± 7.61", "43.43 ± 5.90", "9.14 ± 10.57"),
    "skoop": ("82.77 ± 2.96", "77.70 ± 6.66", "8.49 ± 4.26", "47.65 ± 2.59", "46.18 ± 4.37", "9.06 ± 9.24"),
}

#: Table II, stand dance steady-state gait (rad): phase MAE, Δθ, Δθ_diff
GAIT = {
    "ppo": ("0.216 ± 0.006", "0.761 ± 0.027", "0.100 ± 0.042"),
    "ppo-eqic": ("0.136 ± 0.012", "0.800 ± 0.061", "0.103 ± 0.000"),
    "skoop-nosym": ("0.521 ± 0.179", "0.854 ± 0.222", "0.237 ± 0.142"),
    "skoop": ("0.170 ± 0.015", "0.813 ± 0.049", "0.137 ± 0.054"),
}

#: Table III, the learned Koopman models: |λ(A)|max, κ(C), rank(C)/n, by task and
#: autoencoder (cdae: the -nosym variants, ecdae: the symmetric ones)
KOOPMAN = {
    ("stand-dance", "cdae"): ("0.557 ± 0.012", "(1.61 ± 1.16)e+09", "(69.4 ± 2.9)/141"),
    ("stand-dance", "ecdae"): ("0.613 ± 0.019", "(1.99 ± 0.48)e+09", "(55.8 ± 1.8)/141"),
    ("walk-slope", "cdae"): ("0.551 ± 0.023", "(1.77 ± 0.89)e+09", "(68.6 ± 3.1)/141"),
    ("walk-slope", "ecdae"): ("1.013 ± 0.018", "(1.26 ± 2.41)e+11", "(45.2 ± 13.5)/141"),
    ("push-door", "cdae"): ("0.572 ± 0.017", "(3.96 ± 0.70)e+08", "(71.0 ± 1.4)/129"),
    ("push-door", "ecdae"): ("1.000 ± 0.003", "(8.17 ± 9.07)e+09", "(54.6 ± 1.5)/129"),
}

#: Table IV, push door prediction errors (MSE): reconstruction, 1-step latent,
#: 5-step state right / left, invariant |λ|, and with the invariant mode removed /
#: alone (right / left)
PUSH_DOOR_PREDICTION = {
    "cdae": {
        "reconstruction": "1.503 ± 0.153",
        "1-step latent": "0.283 ± 0.014",
        "H-step state, right": "2.144 ± 0.078",
        "H-step state, left": "3.150 ± 0.143",
    },
    "ecdae": {
        "reconstruction": "1.245 ± 0.152",
        "1-step latent": "0.274 ± 0.017",
        "H-step state, right": "1.778 ± 0.153",
        "H-step state, left": "1.848 ± 0.196",
        "invariant mode's λ": "1.000 ± 0.003",
        "inv. mode removed, right": "3.054 ± 1.047",
        "inv. mode removed, left": "3.524 ± 1.403",
        "inv. mode only, right": "3.186 ± 1.265",
        "inv. mode only, left": "3.555 ± 1.549",
    },
}

#: Table V, SKooP's stand dance command tracking (MSE v_xy, MSE w_z) in the
#: training simulator (Isaac Gym) and the second one (MuJoCo); our condition names.
#: The paper lists no nominal row; its defaults are friction 1.0, armature 0.005.
SIM2SIM = {
    "friction 0.4": {"isaac gym": ("0.0341", "0.2795"), "mujoco": ("0.0245", "0.6017")},
    "friction 1.0": {"isaac gym": ("0.0271", "0.1719"), "mujoco": ("0.0231", "0.5048")},
    "mass +0.5 kg": {"isaac gym": ("0.0273", "0.1656"), "mujoco": ("0.0257", "0.2904")},
    "push 0.3 m/s": {"isaac gym": ("0.0320", "0.1981"), "mujoco": ("0.0257", "0.5325")},
    "armature 0.002": {"isaac gym": ("0.0308", "0.1494"), "mujoco": ("0.0229", "0.4826")},
    "armature 0.005": {"isaac gym": ("0.0406", "0.2339"), "mujoco": ("0.0227", "0.4986")},
}
