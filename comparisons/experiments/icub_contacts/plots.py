"""The figures: the CoM's track against the support polygons (with and without the hand), the robot at the end."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...demos import icub_balance_loop as loop
from ...demos import icub_balance_scenario as sc
from ...experiment import pyplot
from .scenario import ICubContactsSettings

#: the links drawn as a stick figure (chains from the root), by the model's frames
CHAINS = (("hip", "torso"), ("torso", "left_hand"), ("torso", "right_hand"), ("hip", "left_foot"),
          ("hip", "right_foot"))


def _polygon(free: Any, q: np.ndarray, heel: bool) -> np.ndarray:
    from wbc.support import convex_hull, support_points

    contacts = loop.sole_contacts()
    if heel:
        from .trial import models

        h = loop.heel_contact(models()[0])
        h.active = True
        contacts.append(h)
    p = convex_hull(support_points(contacts, free, q))
    return np.vstack([p, p[:1]])


def _finish(plt: Any, fig: Any, axes: Any, used: int, title: str, out: Path, name: str) -> str:
    """One legend, the unused panels off, the title; saved as ``out/name``."""
    axes.flat[0].legend(fontsize=7)
    for ax in list(axes.flat)[used:]:
        ax.axis("off")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def plots(figures: Mapping[str, Any], trials: Sequence[dict[str, Any]], settings: ICubContactsSettings,
          out: Path) -> list[str]:
    """``icub-contacts-com.png`` (per combination of the first trial: the CoM's ground track with the hand's
    contact and without it, the feet's polygon and the polygon with the heel) and ``icub-contacts-end.png``
    (the robot at the end of each combination, a side view of its links)."""
    from .trial import models

    tr = next((t for t in trials if t.get("paths")), None)
    if tr is None:
        return []
    plt = pyplot()
    _, free = models()
    keys = list(tr["paths"])
    cols = min(3, len(keys))
    rows = -(-len(keys) // cols)
    files = []
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 4 * rows), squeeze=False)
    for ax, k in zip(axes.flat, keys):
        p = tr["paths"][k]
        q_end = np.asarray(p["q_end"])
        feet, both = _polygon(free, q_end, False), _polygon(free, q_end, True)
        ax.plot(feet[:, 0], feet[:, 1], "k-", lw=1, label="feet")
        ax.plot(both[:, 0], both[:, 1], "k--", lw=1, label="feet + heel")
        com = np.asarray(p["com"])
        ax.plot(com[:, 0], com[:, 1], "tab:blue", label="CoM, with the hand")
        if "com_no_support" in p:
            c2 = np.asarray(p["com_no_support"])
            ax.plot(c2[:, 0], c2[:, 1], "tab:red", label="CoM, no hand contact")
        ax.set_title(k)
        ax.set_aspect("equal")
        ax.invert_xaxis()  # the robot faces −x: forward is to the right
        ax.set_xlabel("x [m] (forward →)")
    files.append(_finish(plt, fig, axes, len(keys), "the CoM against the support polygon", out,
                         "icub-contacts-com.png"))

    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    centre, size, top = sc.table_in_world()
    for ax, k in zip(axes.flat, keys):
        q = np.asarray(tr["paths"][k]["q_end"])
        pts = {f: free.frame_position(q, f) for f in ("hip", "torso", "left_hand", "right_hand", "left_foot",
                                                       "right_foot", loop.bd.HEEL, sc.GRASP_FRAME)}
        for a, b in CHAINS:
            ax.plot([pts[a][0], pts[b][0]], [pts[a][2], pts[b][2]], "k-o", ms=3)
        ax.plot([centre[0] - size[0] / 2, centre[0] + size[0] / 2], [top, top], color="tab:brown", lw=4,
                label="table top")
        ax.plot(*pts[loop.bd.HEEL][[0, 2]], "bs", label="heel")
        ax.plot(*pts[sc.GRASP_FRAME][[0, 2]], "r^", label="grasp frame")
        ax.axhline(0.0, color="0.5", lw=1)
        ax.set_aspect("equal")
        ax.invert_xaxis()
        ax.set_title(k)
    files.append(_finish(plt, fig, axes, len(keys), "the robot at the end (side view)", out,
                         "icub-contacts-end.png"))
    return files
