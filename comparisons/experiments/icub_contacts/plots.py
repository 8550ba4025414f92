"""The figures: final errors beside Table II, the CoM against the support polygon, the priority profiles."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...demos import icub_reaching as scen
from ...experiment import pyplot
from .scenario import COMBOS, CONTACTS, OBJECTS, PAPER, ICubContactsSettings, combo_key, icub


def plots(figures: Mapping[str, Any], trials: Sequence[dict[str, Any]], settings: ICubContactsSettings,
          out: Path) -> list[str]:
    """``icub-contacts-errors.png`` (Table II beside the paper's), ``-com.png`` (the CoM's ground path
    against the polygons), ``-priority.png`` (the priority profiles of the first trial)."""
    plt = pyplot()

    files = []
    keys = [combo_key(*x) for x in COMBOS]
    x = np.arange(len(keys))
    cases = [(case, label, col) for case, label, col in
             (("ours", "posture prior", "tab:blue"), ("joint_prior", "joint ProMP prior", "tab:purple"))
             if case in figures["combos"][keys[0]]]
    w = 0.8 / len(cases)
    fig, axes = plt.subplots(1, 2, figsize=(14, 4), sharey=True)
    for j, (ax, side) in enumerate(zip(axes, ("left", "right"))):
        for i, (case, label, col) in enumerate(cases):
            m = [figures["combos"][k][case][f"{side}_error_cm"]["mean"] for k in keys]
            s = [figures["combos"][k][case][f"{side}_error_cm"]["std"] for k in keys]
            ax.bar(x + (i - (len(cases) - 1) / 2) * w, m, w, yerr=s, color=col, label=label, capsize=2)
        pm = [PAPER[c][2 * j] for c in COMBOS]
        ps = [PAPER[c][2 * j + 1] for c in COMBOS]
        ax.errorbar(x, pm, yerr=ps, fmt="k_", ms=16, mew=2, capsize=3, label="paper (Table II)")
        ax.set_xticks(x, [k.replace("-", "\n") for k in keys])
        ax.set_title(f"{side} task ({'supporting contact' if side == 'left' else 'reaching'})")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("final task error [cm]")
    fig.suptitle("icub-contacts: all nine combinations from single-arm demonstrations (mean ± std)")
    fig.tight_layout()
    fig.savefig(out / "icub-contacts-errors.png", dpi=100)
    plt.close(fig)
    files.append("icub-contacts-errors.png")

    tr = next((t for t in trials if "paths" in t), None)
    if tr is not None:
        robot = icub()
        home = scen.home_posture(robot)
        feet = scen.support_polygon(robot, home)
        fig, ax = plt.subplots(figsize=(6, 6))
        poly = np.vstack([feet, feet[:1]])
        ax.plot(-poly[:, 0], -poly[:, 1], "k-", label="feet support polygon")
        cols = {"blue": "tab:blue", "green": "tab:green", "red": "tab:red"}
        for contact in CONTACTS:
            p = scen.CONTACTS[contact]
            ax.plot(-p[0], -p[1], "s", color=cols[contact], ms=9)
            supp = scen.support_polygon(robot, home, [p])
            sp = np.vstack([supp, supp[:1]])
            ax.plot(-sp[:, 0], -sp[:, 1], "--", color=cols[contact], lw=0.8)
        for obj, mk in zip(OBJECTS, ("^", "o", "*")):
            p = scen.OBJECTS[obj]
            ax.plot(-p[0], -p[1], mk, color="k", ms=9, label=obj)
        for contact, obj in COMBOS:
            com = np.asarray(tr["paths"][combo_key(contact, obj)]["com"])
            ax.plot(-com[:, 0], -com[:, 1], color=cols[contact], lw=1)
            ax.plot(-com[-1, 0], -com[-1, 1], ".", color=cols[contact])
        ax.set_xlabel("forward [m] (−x of root_link)")
        ax.set_ylabel("left [m] (−y)")
        ax.set_aspect("equal")
        ax.set_title("CoM ground projection (9 combinations), feet polygon,\ncontacts (squares; dashed: polygon with the contact)")
        ax.legend(fontsize=8, loc="lower left")
        fig.tight_layout()
        fig.savefig(out / "icub-contacts-com.png", dpi=100)
        plt.close(fig)
        files.append("icub-contacts-com.png")
        profs = [(case, label, tr["profiles"][case]) for case, label in
                 (("ours", "posture prior"), ("joint_prior", "joint ProMP prior"))
                 if case in tr.get("profiles", {}) and tr["profiles"][case]["t"]]
        if profs:
            fig, axes = plt.subplots(1, len(profs), figsize=(6 * len(profs), 3.5), sharey=True, squeeze=False)
            for ax, (case, label, p) in zip(axes[0], profs):
                ax.semilogy(p["t"], p["left"], color="tab:blue", label="left contact: tr Σx")
                ax.semilogy(p["t"], p["right"], color="tab:orange", label="right reach: tr Σx")
                ax.semilogy(p["t"], p["prior_left"], ":", color="tab:blue", label="prior at left hand: tr J Σq Jᵀ")
                ax.semilogy(p["t"], p["prior_right"], ":", color="tab:orange", label="prior at right hand")
                ax.set_xlabel("t [s]")
                ax.set_title(f"{label}: priority profile ({combo_key(*COMBOS[-1])}, first trial)", fontsize=10)
                ax.legend(fontsize=8)
            axes[0][0].set_ylabel("variance [(m/s²)²]")
            fig.tight_layout()
            fig.savefig(out / "icub-contacts-priority.png", dpi=100)
            plt.close(fig)
            files.append("icub-contacts-priority.png")
    return files
