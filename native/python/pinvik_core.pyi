"""PinvIK native IK solver: Blender-convention skeletons, Jacobian and closed-form IK.

All arrays are float64 numpy arrays; matrices are row-major (n, 4, 4) as numpy prints them.
Bad input raises ValueError naming the argument: non-finite numbers, coordinates, lengths or scales
beyond 1e12 in magnitude, and a start pose beyond 1e15 (scales multiplied down a chain), since those
would overflow. Any other input gives finite results and never crashes.
"""
from typing import Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

FloatArray = npt.NDArray[np.float64]
Vec3Like = Sequence[float] | FloatArray

class Skeleton:
    """Bones in parent-before-child order: rest = Bone.matrix_local, lengths = Bone.length."""
    def __init__(self, parents: npt.ArrayLike, rest: npt.ArrayLike, lengths: npt.ArrayLike) -> None: ...
    @property
    def bone_count(self) -> int: ...
    @property
    def parents(self) -> list[int]: ...
    def set_ik(
        self,
        bone: int,
        lock: tuple[bool, bool, bool] = (False, False, False),
        use_limit: tuple[bool, bool, bool] = (False, False, False),
        min: Vec3Like = (0.0, 0.0, 0.0),
        max: Vec3Like = (0.0, 0.0, 0.0),
        stiffness: Vec3Like = (0.0, 0.0, 0.0),
        stretch: float = 0.0,
    ) -> None:
        """Blender's lock_ik_*, use_ik_limit_*, ik_min_*/ik_max_* (radians), ik_stiffness_*, ik_stretch."""
    def get_ik(self, bone: int) -> dict: ...
    def set_inheritance(
        self, bone: int, inherit_rotation: bool = True, inherit_scale: str = "FULL", local_location: bool = True
    ) -> None:
        """Blender's Bone.use_inherit_rotation, inherit_scale ('FULL', 'FIX_SHEAR', 'ALIGNED', 'AVERAGE',
        'NONE', 'NONE_LEGACY') and use_local_location, composed as Blender does."""
    def get_inheritance(self, bone: int) -> dict: ...
    def basis_from_pose(self, pose: npt.ArrayLike, bones: Sequence[int]) -> FloatArray:
        """matrix_basis of `bones` that gives PoseBone.matrix `pose` (n,4,4) -> (m,4,4), or (F,n,4,4) -> (F,m,4,4)."""
    def fk(self, basis: npt.ArrayLike) -> FloatArray:
        """PoseBone.matrix of every bone from matrix_basis: (n,4,4) -> (n,4,4), or (F,n,4,4) -> (F,n,4,4)."""
    def frame_turns(self, basis: npt.ArrayLike, bones: Sequence[int], anchors: Sequence[int]) -> FloatArray:
        """(F-1, len(bones)) angle each bone turns between frames in its anchor's space (-1: the armature),
        the poses by FK of basis (F,n,4,4)."""

def swing_twist(basis: npt.ArrayLike) -> FloatArray:
    """(n,3) angles (x, y, z) the limits bound: rotation = exp([x,0,z]) @ rotY(y)."""

class Target:
    bone: int
    position: FloatArray
    rotation: Optional[FloatArray]
    weight: float
    rotation_weight: float
    chain: int
    use_tail: bool
    pole: Optional[FloatArray]
    pole_angle: float
    priority: int  # higher first: the lowest priority's targets get what the others' null space leaves
    def __init__(
        self,
        bone: int,
        position: Vec3Like,
        rotation: Optional[npt.ArrayLike] = None,
        weight: float = 1.0,
        rotation_weight: float = 1.0,
        chain: int = 0,
        use_tail: bool = True,
        pole: Optional[Vec3Like] = None,
        pole_angle: float = 0.0,
        priority: int = 0,
    ) -> None: ...

class Options:
    method: str  # "pinv", "dls", "analytic", "lm"
    max_iterations: int
    tolerance: float
    rotation_tolerance: float
    damping: float
    step: float
    max_halvings: int
    max_step: float
    rest_weight: float
    use_stretch: bool
    root_translation: bool
    restarts: int
    seed: int
    iteration_budget: int  # most iterations of one solve (one frame) over its first run and all restarts
    restart_budget: float  # most work beyond the first run (restarts, targets set aside); an iteration costs rows x DOFs
    split_groups: bool  # each independent group its own problem, units upstream first; False: every target in one system (benchmarks)
    threads: int  # SequenceSolver: independent groups side by side on up to this many threads (0: one per core), the same bits as 1
    warm_start: bool  # SequenceSolver: each frame from the previous result (True) or from its own pose, poses[f] else basis0, as Blender's IK (False: each frame solve() of its own inputs)
    @property
    def preferred(self) -> Optional[FloatArray]: ...
    def __init__(
        self,
        method: str = "dls",
        max_iterations: int = 100,
        tolerance: float = 1e-5,
        rotation_tolerance: float = 1e-5,
        damping: float = 1e-3,
        step: float = 1.0,
        max_halvings: int = 12,
        max_step: float = 1.0,
        rest_weight: float = 0.0,
        preferred: Optional[npt.ArrayLike] = None,
        beta: Optional[npt.ArrayLike] = None,
        use_stretch: bool = True,
        root_translation: bool = False,
        restarts: int = 20,
        seed: int = 0,
        iteration_budget: int = 10000,
        restart_budget: float = 2e6,
        split_groups: bool = True,
        threads: int = 0,
        warm_start: bool = True,
    ) -> None: ...

class Result:
    @property
    def basis(self) -> FloatArray: ...  # (n,4,4)
    @property
    def residuals(self) -> FloatArray: ...  # (k,)
    @property
    def rotation_residuals(self) -> FloatArray: ...  # (k,)
    @property
    def target_converged(self) -> npt.NDArray[np.bool_]: ...  # (k,) each target within tolerance
    @property
    def iterations(self) -> int: ...  # summed over the independent groups and their restarts
    @property
    def converged(self) -> bool: ...  # every target

class SequenceResult:
    @property
    def basis(self) -> FloatArray: ...  # (F,n,4,4), a read-only view that keeps the result alive, or the `out` it was solved into
    @property
    def residuals(self) -> FloatArray: ...  # (F,k)
    @property
    def rotation_residuals(self) -> FloatArray: ...  # (F,k)
    @property
    def iterations(self) -> npt.NDArray[np.int32]: ...  # (F,)
    @property
    def converged(self) -> npt.NDArray[np.bool_]: ...  # (F,)
    @property
    def target_converged(self) -> npt.NDArray[np.bool_]: ...  # (F,k)
    @property
    def turns(self) -> FloatArray: ...  # (F, m) with SequenceSolver.track_turns, else (F, 0)

def independent_groups(skeleton: Skeleton, basis: npt.ArrayLike, targets: Sequence[Target],
                       options: Optional[Options] = None) -> list[list[int]]:
    """Target indices in groups that cannot affect each other: two targets share a group when their
    chains share a bone that can move, or one's chain moves the other's effector. solve and
    solve_sequence solve each group on its own, bit-identical to solving it alone."""
def solve(skeleton: Skeleton, basis: npt.ArrayLike, targets: Sequence[Target],
          options: Optional[Options] = None) -> Result: ...
def solve_sequence(skeleton: Skeleton, basis0: npt.ArrayLike, targets: Sequence[Target],
                   positions: npt.ArrayLike, rotations: Optional[npt.ArrayLike] = None,
                   options: Optional[Options] = None, poses: Optional[npt.ArrayLike] = None) -> SequenceResult:
    """positions (F,k,3); rotations (F,k,3,3) apply to the targets created with a rotation; poses
    (F,n,4,4) is each frame's matrix_basis: the bones no target moves follow it, the others take its
    location and scale (their rotation is solved, starting from the previous frame's). Each frame is what
    solve() gives from the previous frame's result to rounding (the angles a frame ends with carry over,
    where solve() decomposes its basis again), or a step apart where a solve ends on a threshold (a
    stall short of an unreachable goal, the rest objective's last gain). With Options.warm_start=False
    each frame starts from its own pose instead (poses[f] whole, else basis0), as Blender's IK starts
    from the keyed pose: it is then solve() of that frame alone, bit for bit."""

class SequenceSolver:
    """solve_sequence in pieces: each solve() goes on from the last frame solved, so the pieces together
    give one solve_sequence call's bits (a bake cut into chunks for progress and cancel)."""
    def __init__(self, skeleton: Skeleton, basis0: npt.ArrayLike, targets: Sequence[Target],
                 options: Optional[Options] = None) -> None: ...
    def solve(self, positions: npt.ArrayLike, rotations: Optional[npt.ArrayLike] = None,
              poses: Optional[npt.ArrayLike] = None, out: Optional[npt.NDArray[np.float64]] = None) -> SequenceResult:
        """The next F frames; with `out` (writeable, C-contiguous float64 (F, n, 4, 4)) the bases are
        written there and the result's basis is `out`. Should a frame throw, frames_done tells how many
        rows of `out` hold results; with groups side by side the rows after them may be partly written."""
    def track_turns(self, bones: Sequence[int], anchors: Sequence[int]) -> None:
        """From the next frame on, each result's turns: Skeleton.frame_turns' angles, measured on the poses
        the solve has just computed, from the frame solved before (0 on the solver's first frame)."""
    @property
    def frames_done(self) -> int: ...

# Baked bases as key values (basis (F, n, 4, 4); bones: indices into n, None for all).
def rotation_channels(basis: npt.ArrayLike, bones: Optional[Sequence[int]] = None, mode: str = "QUATERNION",
                      previous: Optional[npt.ArrayLike] = None) -> FloatArray:
    """(F, m, C) values in Blender's rotation mode ('QUATERNION' w,x,y,z; 'AXIS_ANGLE' angle,x,y,z;
    an Euler order x,y,z), continuous across frames from previous (m, C): quaternions keep the
    hemisphere of the frame before, Euler angles never jump by more than pi."""
def basis_scales(basis: npt.ArrayLike, bones: Optional[Sequence[int]] = None) -> FloatArray:
    """(F, m, 3) column lengths, all negated on a negative determinant (Blender's scale)."""
def frame_turns(basis: npt.ArrayLike, bones: Optional[Sequence[int]] = None) -> FloatArray:
    """(F - 1, m) radians each bone's rotation turns from one frame to the next."""
