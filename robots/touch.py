"""Switching a contact on when the robot touches something: a touch sensor from the plant's contact forces.

A hand that approaches a table should become a supporting contact when it
touches the table, not at a scheduled time: :class:`TouchSwitch` is a loop
observer (:class:`wbc.loop.Observer`) that reads, at every state, the normal
force the plant reports on a link (:meth:`robots.BulletPlant.contact_forces`)
and switches a :class:`wbc.contacts.Contact` on when it exceeds ``on_force``
(N) and off when it falls below ``off_force`` (hysteresis, so that a light
bouncing touch does not toggle it every step; ``allow_off=False``: never
off).  The first reading is at the second state (``k = 1``, after a plant
step): a contact given active goes off there if nothing touches it.  The controller's next step
then has the contact's kinematic constraint and its forces::

    hand = PointContact("left_hand", mu=0.5, active=False)
    ctl = WholeBodyController(robot, prior, tasks, "bayes", contacts=feet + [hand])
    switch = TouchSwitch(plant, hand, link="l_hand", on_force=2.0)
    wbc.loop.run(ctl, plant, q0, None, T, observers=[switch])
    switch.events        # [(t, "on"), ...]

``link`` is a URDF link or any frame of the robot (the link that carries it).
The force is the sum of the link's contact points' normal forces, so a touch
anywhere on the link counts — the contact's own frame says where the
controller then holds it.
"""

from __future__ import annotations

import numpy as np

from wbc.contacts import Contact
from wbc.errors import InputError
from wbc.loop import Observer


class TouchSwitch(Observer):
    """Switch ``contact`` on when the plant's normal force on ``link`` exceeds ``on_force`` (N), off below ``off_force``."""

    def __init__(self, plant, contact: Contact, link: str, on_force: float = 2.0, off_force: float = 0.5,
                 allow_off: bool = True):
        if not callable(getattr(plant, "contact_forces", None)):
            raise InputError(f"TouchSwitch needs a plant that reports contact forces (robots.BulletPlant), got "
                             f"{type(plant).__name__}")
        plant.contact_forces()  # the kinematic plant raises InputError here: it simulates no contacts
        if not isinstance(contact, Contact):
            raise InputError(f"TouchSwitch switches a wbc.contacts.Contact (PointContact, SurfaceContact), got "
                             f"{type(contact).__name__}")
        number = (int, float, np.integer, np.floating)
        if not (isinstance(on_force, number) and isinstance(off_force, number) and not isinstance(on_force, bool)
                and not isinstance(off_force, bool) and np.isfinite(on_force) and np.isfinite(off_force)
                and 0 <= off_force <= on_force):
            raise InputError(f"TouchSwitch: need 0 <= off_force <= on_force (N), got {off_force!r}, {on_force!r}")
        self.plant, self.contact, self.on_force, self.off_force = plant, contact, float(on_force), float(off_force)
        self.allow_off = bool(allow_off)
        self.link = plant.world.body_link(link) if hasattr(plant, "world") else link
        #: ``[(t, "on" | "off"), ...]``
        self.events: list[tuple[float, str]] = []
        #: the normal force (N) on the link at the last state
        self.force = 0.0
        normals = getattr(plant, "normal_forces", None)
        self._normal_forces = normals if callable(normals) else (
            lambda: {k: sum(p.normal_force for p in lc.points) for k, lc in plant.contact_forces().items()})

    def state(self, k: int, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self.force = float(self._normal_forces().get(self.link, 0.0)) if k > 0 else 0.0
        if not self.contact.active and self.force > self.on_force:
            self.contact.active = True
            self.events.append((t, "on"))
        elif self.contact.active and self.allow_off and self.force < self.off_force and k > 0:  # k = 0: no reading yet
            self.contact.active = False
            self.events.append((t, "off"))
