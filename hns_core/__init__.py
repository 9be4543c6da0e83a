"""hns_core: the head–neck–spine model and its numerics (numpy, scipy, pinocchio; defusedxml for uploaded XML).

Modules, in the order data flows through them::

    subject      anthropometry: segments, defaults and their sources, overrides, validation
    chain        the Pinocchio model of a subject, its URDF, absolute <-> relative angles
    equations    the equations of motion in closed form (the one place they are written out)
    dynamics     inverse dynamics (batched RNEA + springs), M, K, joint moments, CG forces
    stability    eigen-analysis of the upright posture, critical spring stiffness
    errors       the exception tree
"""
