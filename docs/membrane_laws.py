"""The membrane laws in uniaxial tension, without fluid: the table of docs/validation.md, "Membrane laws".

    python docs/membrane_laws.py          (from the repository's root; a few seconds)

Principal tension T1/G_s at T2 = 0 against e1 = (l1^2 - 1)/2 for: the exact neo-Hookean and Skalak (C = 1)
laws; the continuum laws of membranes/forces.py on a flat patch (tests/unit/test_membrane_laws.py holds them to
1e-9); the study's spring network (Eq. 7, k_s = 4 G_s / sqrt 3 by Eq. 12) stretched along its edges (x) and
across them (y); and the effective moduli of the spring network with Table II's area terms.
"""
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from membranes import forces as F  # noqa: E402
from tests.unit.test_membrane_laws import (continuum, neo_hookean_t1, patch, skalak_t1,  # noqa: E402
                                           spring_network)


def rotated(net):
    """The same network turned by 90 degrees: the stretch then runs across its edges."""
    net.X = net.X[:, [1, 0, 2]] * np.array([1.0, -1.0, 1.0])
    return net


def main():
    gs = 1.0
    k_s = 4 * gs / math.sqrt(3)
    rows = ["| e1 | neo-Hookean (exact) | continuum neo-Hookean | spring network along edges | across edges | "
            "Skalak C = 1 (exact) | continuum Skalak |", "|---|---|---|---|---|---|---|"]
    X, tri = patch(10, 10)
    for e1 in (0.01, 0.1, 0.25, 0.5, 1.0):
        l1 = math.sqrt(1 + 2 * e1)
        nh = neo_hookean_t1(l1)
        fem = continuum(X, tri, F.NEO_HOOKEAN).uniaxial(e1)[1]
        along = spring_network(k_s).uniaxial(e1)[1]
        across = rotated(spring_network(k_s)).uniaxial(e1)[1]
        sk = skalak_t1(l1, 1.0)
        fsk = continuum(X, tri, F.SKALAK).uniaxial(e1)[1]
        rows.append(f"| {e1:g} | {nh:.4f} | {fem:.4f} | {along:.4f} ({along / nh - 1:+.1%}) | "
                    f"{across:.4f} ({across / nh - 1:+.1%}) | {sk:.4f} | {fsk:.4f} |")
    print("\n".join(rows))
    print()
    print("| Table II terms on | G_eff (N/m) | G_eff / Eq. 12 | K_eff (N/m) | K_eff / G_eff |")
    print("|---|---|---|---|---|")
    k_s = 7e-4
    for label, k_al, k_ag in (("k_s", 0, 0), ("k_s + k_al", 2e-5, 0), ("k_s + k_ag", 0, 3e-4),
                              ("k_s + k_al + k_ag", 2e-5, 3e-4)):
        net = spring_network(k_s, k_al, k_ag)
        eps = 1e-5
        K = net.tensions(1 + eps, 1 + eps)[0] / (2 * eps)
        Y = net.uniaxial(eps + eps * eps / 2)[1] / eps
        G = Y * K / (4 * K - Y)
        print(f"| {label} | {G:.4g} | {G / (math.sqrt(3) * k_s / 4):.4f} | {K:.4g} | {K / G:.3f} |")


if __name__ == "__main__":
    main()
