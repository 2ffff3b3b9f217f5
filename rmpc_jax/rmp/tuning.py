"""Fixed tuning constants of the RMPflow field, each defined and documented once here.

These are the shape constants of the leaves, gates and the car's approach that RMPC does not
sample (the sampled ones are the weights, :mod:`rmpc_jax.rmp.weights`). Every module of
:mod:`rmpc_jax.rmp` and the NumPy reference read them from here. Units: metres, seconds,
radians; a dimensionless constant says so.
"""

from __future__ import annotations

import numpy as np

# --------------------------------------------------------------------------- robot limits

MAX_SPEED = 0.3  # m/s: reference pusher speed limit; the field does not clip, the robot layer does
MAX_ACCEL = 2.0  # m/s^2: reference pusher acceleration limit (clipped by the robot layer)

# --------------------------------------------------------------------------- geometry

SMAX_T = 0.005  # m: temperature of the conservative soft max in footprint_distance
MAX_CURVATURE = 20.0  # m/s^2: cap on |Jdot qdot| of a distance map

# --------------------------------------------------------------------------- leaves

ATTRACTOR_SOFTNESS = 10.0  # 1/m: soft-normalisation length 1/alpha of the attractors
ATTRACTOR_SIGMA = 0.1  # m: the attractor metric is isotropic within ~sigma of the goal
METRIC_FLOOR = 0.05  # dimensionless: isotropic part of the attractor metric far from the goal
FIELD_SOFTNESS = 1.0  # dimensionless: soft-normalisation of the pushing field
AVOID_ZMIN = 0.02  # fraction of avoid_range: distance floor of avoidance, caps its metric at ~48x
V_OFF = 0.01  # m/s: the avoidance metric is zero once receding faster than this
V_APPROACH = 0.1  # m/s: approach speed at which the avoidance metric is fully on
PINV_RTOL = 1e-6  # dimensionless: relative eigenvalue cutoff of the 2x2 pseudo-inverse (float32)

# --------------------------------------------------------------------------- push gates

SIN_CONE_IN = float(np.sin(np.deg2rad(20.0)))  # sine of the lateral cone: fully "behind" inside
SIN_CONE_OUT = float(np.sin(np.deg2rad(35.0)))  # sine of the lateral cone: not at all beyond
CONTACT_NEAR = 0.02  # m clearance: the contact gate is fully on below this
CONTACT_FAR = 0.06  # m clearance: the contact gate is off above this
ORBIT_ANGLE = 0.5  # rad: the orbit speed ramps to full beyond this angle from the push axis
COS_FRONT = 0.7  # cosine: approach metric is push-axis only within ~45 deg of the front
FIELD_REACH = 0.3  # m clearance: the pushing field's metric halves at this distance

# --------------------------------------------------------------------------- push direction

OFFSET_RAMP = float(np.deg2rad(5.0))  # rad: detour turn at which the off-centre push is fully on
GOAL_FALLBACK = (1.0, 0.0)  # unit vector: push direction when the target sits on the goal
FACE_HYSTERESIS = float(np.deg2rad(20.0))  # rad: snap_direction keeps a face up to 45 deg + this
# rad: largest detour turn of a robot that turns (disc, car); pushing with friction 0.5 drags
# the target at most atan(0.5) ~ 27 deg off the face normal.
DETOUR_MAX = float(np.deg2rad(25.0))

# --------------------------------------------------------------------------- car approach

RS_SAMPLES = 16  # count: poses per Reeds–Shepp word checked for collisions
RS_WORDS = 12  # count: the shortest Reeds–Shepp words charged for collisions and chosen from (of 44)
RS_BRAKE = 1.0  # m/s^2: deceleration planned into a cusp and into the pre-push pose
RS_COLLISION_COST = 10.0  # m charged per m of a word's length along which the car collides
RS_SOFT = 0.01  # m: a pose's collision grows from 0 to 1 over this depth of overlap
RS_FINAL = 0.02  # m: the path's last stretch may touch the target (it may end in contact)
RS_GEAR = 0.05  # m: charge to a word that starts against the car's motion, on top of braking
RS_SKIP = 0.01  # m: a first segment this short counts as done (the cusp is reached)
RS_CREEP = 0.05  # m/s: least approach speed, so that the car reaches each cusp
VIA_REACHED = 0.15  # m: a car this close to its via pose drives on to the pre-push pose (rmp.via)
LINE_ACROSS_IN = 0.02  # m: a car is lined up within this of the push axis (beyond the slack)
LINE_ACROSS_OUT = 0.05  # m: and not at all beyond this
LINE_COS_IN = float(np.cos(np.deg2rad(15.0)))  # cosine: and with its heading within 15 deg of u
LINE_COS_OUT = float(np.cos(np.deg2rad(25.0)))  # cosine: not at all beyond 25 deg
LINE_AHEAD = 0.1  # m: lined up fades out over this past the contact pose
