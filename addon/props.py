# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's data on each armature object: its target list and solver settings."""
import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)


class PINVIK_PG_target(bpy.types.PropertyGroup):
    """One goal for one effector bone (the add-on's own counterpart of an IK constraint)."""
    enabled: BoolProperty(name="Enabled", default=True, description="Solve for this target")
    bone: StringProperty(name="Effector", description="Pose bone whose tail (or head) is pulled to the goal")
    goal: PointerProperty(name="Goal", type=bpy.types.Object,
                          description="Object whose location (and rotation) the effector should reach")
    goal_bone: StringProperty(name="Goal Bone",
                              description="When the goal is an armature: the bone whose head is the goal")
    use_tail: BoolProperty(name="Use Tail", default=True,
                           description="Pull the effector bone's tail; off pulls its head (the bone itself stays)")
    use_rotation: BoolProperty(name="Rotation", default=False,
                               description="Also turn the effector bone to the goal's rotation")
    weight: FloatProperty(name="Weight", default=1.0, min=0.0, max=1.0,
                          description="How much this target counts against the others")
    rotation_weight: FloatProperty(name="Rotation Weight", default=1.0, min=0.0, max=1.0,
                                   description="Weight of the rotation goal relative to the position goal")
    chain_count: IntProperty(name="Chain Length", default=0, min=0, max=255,
                             description="Bones moved: the effector and its nearest parents (0 = up to the root)")
    pole: PointerProperty(name="Pole", type=bpy.types.Object,
                          description="Object the chain's bend should point at, as the IK constraint's pole")
    pole_bone: StringProperty(name="Pole Bone", description="When the pole is an armature: the bone whose head is the pole")
    pole_angle: FloatProperty(name="Pole Angle", default=0.0, subtype='ANGLE', min=-3.14159265, max=3.14159265,
                              description="Turn of the chain about its root-to-goal axis, as the IK constraint's")
    constraint: StringProperty(name="Constraint",
                               description="Name of the IK constraint this target was read from (muted while solving)")
    residual: FloatProperty(name="Residual", default=-1.0, subtype='DISTANCE', precision=6,
                            description="Distance from effector to goal after the last solve (-1: not solved yet)")
    rotation_residual: FloatProperty(name="Rotation Residual", default=-1.0, subtype='ANGLE', precision=6,
                                     description="Rotation error after the last solve (-1: not solved yet)")


def _live_goals_switched(settings, context):
    from . import live_goals
    live_goals.remember(settings.id_data)


class PINVIK_PG_settings(bpy.types.PropertyGroup):
    """Per-armature target list and solver settings."""
    targets: CollectionProperty(type=PINVIK_PG_target)
    active_index: IntProperty(name="Active Target", default=0, description="The target selected in the list")
    method: EnumProperty(
        name="Method", default='dls', description="How the solver steps towards the goals",
        items=[('dls', "Damped Least Squares", "Robust default: damped Jacobian steps, safe near singularities"),
               ('pinv', "Pseudo-Inverse", "Plain Jacobian pseudo-inverse steps (falls back to damping when stuck)"),
               ('lm', "Levenberg-Marquardt", "Bound-constrained optimisation of the same error"),
               ('analytic', "Two-Bone", "Closed-form two-bone IK; every target needs a chain of 2")])
    iterations: IntProperty(name="Iterations", default=100, min=1, max=100000,
                            description="Most iterations per solve")
    tolerance: FloatProperty(name="Tolerance", default=1e-5, min=1e-9, max=1.0, subtype='DISTANCE', precision=6,
                             description="Stop when every effector is this close to its goal (and rotations within "
                                         "the same number in radians)")
    damping: FloatProperty(name="Damping", default=1e-3, min=0.0, max=1.0, precision=4,
                           description="Smallest damping of the steps; more is smoother near straight limbs, slower")
    rest_weight: FloatProperty(name="Rest Stiffness", default=0.0, min=0.0, max=1.0,
                               description="Pull towards the rest pose within what the targets leave free "
                                           "(the null space); 0 = off")
    restarts: IntProperty(name="Restarts", default=20, min=0, max=1000,
                          description="When a solve misses, retries from nearby starts (the one nearest the "
                                      "current pose wins); 0 = off, faster on goals out of reach")
    bake_start: EnumProperty(
        name="Bake From", default='POSE',
        description="Where each frame of a bake starts solving from",
        items=[('POSE', "Keyed Pose", "Each frame from its keyed (or current) pose, as Blender's IK starts: the "
                                      "bake shows what the constraints show, whatever frames came before"),
               ('PREVIOUS', "Previous Frame", "Each frame from the one before: fewer steps on long chains, but "
                                              "what the goals leave free (a knee's swivel, a bone's twist) drifts "
                                              "with the motion over a long bake")])
    drag_preference: FloatProperty(name="Pose Preference", default=1.0, min=0.0, max=1.0,
                                   description="While dragging, how fast the bones the drag does not need go "
                                               "back to the pose the drag started from (within what the dragged "
                                               "bone and the pins leave free); 0 = off")
    live_goals: BoolProperty(name="Live Goals", default=False, update=_live_goals_switched,
                             description="Solve again at once whenever a goal of an enabled target moves "
                                         "(writes plain rotations, keyed when auto-keying is on)")
    insert_keyframes: BoolProperty(name="Insert Keyframes", default=False,
                                   description="Key the solved rotations at the current frame")


CLASSES = (PINVIK_PG_target, PINVIK_PG_settings)
