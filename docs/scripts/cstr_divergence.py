"""How far apart the CSTR's candidate models are in observation space across the input range:
KL(N_m || N_M13) = 1/2 dz^T Sigma^-1 dz for the predicted observation z = (y, dy/dF1), with the
covariance the paper method estimates at start-up (seed 1). Used in docs/method.md.

    python docs/scripts/cstr_divergence.py
"""

import numpy as np

from idopt import Run, load_scenario


def main() -> None:
    run = Run(load_scenario("cstr_paper"), seed=1)
    models = {m.name: m for m in run.models}
    theta = np.array([0.0195])  # impurity C_D,in of family 3 (the plant's C_D at F1 = 10)
    names = ["M11", "M12", "M31", "M21"]
    print("F1 [L/min] " + " ".join(f"KL({n},M13)" for n in names))
    for f1 in (0.1, 1.0, 2.0, 3.0, 4.0, 4.7, 6.0, 8.0, 10.0):
        z = {}
        for name in [*names, "M13"]:
            ss = models[name].solve(np.array([f1]), theta, run.case.initial_state_guess(None))
            z[name] = np.concatenate([ss.y, ss.dydu.T.ravel()])
        kl = [0.5 * run.observation_model.mahalanobis2((z[n] - z["M13"])[None])[0] for n in names]
        print(f"{f1:10.1f} " + " ".join(f"{v:11.4g}" for v in kl))


if __name__ == "__main__":
    main()
