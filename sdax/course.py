"""Courses: TOML files -> validated `Course` data -> one compiled MuJoCo scene.

Host build layer: numpy + `mujoco.MjSpec` only (no Warp, no torch).

A track runs along +x from x = 0 (the track start). It is one flat starting block followed by
`count` obstacle blocks, all `block_length` long and `track_width` wide, then a flat run-out.
Each obstacle's geometry starts `obstacle_offset` into its block (0.025 m, as in the authors' terrain).
Every world of a batch gets the same track; z = 0 is the height of the starting block.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
COURSE_DIR = ROOT / "courses"
ROBOT_DIR = ROOT / "robots"

# Obstacle type ids of the observation's one-hot (paper: "Obstacle info", 5 wide; ids of the authors' code).
# The wall-jump wall shares the "tilt" id: both are walls standing on the track.
OBSTACLE_IDS = {"walk": 0, "tilt": 1, "wall": 1, "crawl": 2, "climb": 3, "leap": 4}
NUM_OBSTACLE_TYPES = 5
RUNOUT_BLOCKS = 2
BACKSTOP = 1.0  # metres of flat ground behind the track start
ENGAGE_AHEAD = 1.2  # a flat block between obstacles shows the next obstacle from this far before its block (the
                    # authors' engaging_next_threshold)
GROUND_THICKNESS = 1.0
TERRAIN_CONTYPE, TERRAIN_CONAFFINITY = 1, 2  # robot geoms are contype 2 / conaffinity 1: no self-collision


class CourseError(ValueError):
    """A course file is missing, malformed or out of range; the message is one line."""


@dataclass(frozen=True)
class Obstacle:
    """One obstacle kind and its dimensions (metres)."""

    kind: str
    """Obstacle kind: leap, climb, crawl or wall."""
    count: int
    """Obstacles per track (one per block)."""
    spacing: int = 1
    """Blocks from one obstacle to the next: 1 back to back (the paper's evaluated track), 2 a flat block between
    (the authors' training terrain, one obstacle every 4 m)."""
    length: float = 0.0
    """leap: gap length along x."""
    depth: float = 0.0
    """leap: pit depth below the track; crawl/wall: extent along x."""
    height: float = 0.0
    """climb: step height; crawl: bar bottom above the block floor; wall: wall height."""
    thickness: float = 0.0
    """crawl: vertical thickness of the bar."""


@dataclass(frozen=True)
class Terminations:
    """Episode termination limits used in training (evaluation keeps only trunk contact and timeout)."""

    roll: float
    """|roll| above this ends the episode (rad)."""
    pitch: float
    """|pitch| above this ends the episode (rad)."""
    z_low: float
    """Base height above the track start below this ends the episode (m); <= -1 disables. Not checked while
    the base is within the trunk's half-length of a gap (the authors' obstacle-conditioned threshold)."""
    z_high: float
    """Base height above the track start above this ends the episode (m)."""
    out_of_track: float
    """|d_left - d_right| above this ends the episode (m)."""
    trunk_contact: bool = True
    """Trunk or IMU-box contact with the terrain ends the episode."""


@dataclass(frozen=True)
class RewardScales:
    """Task reward coefficients (Table: task rewards). Each term is multiplied by the policy dt when
    `dt_scaling` is on, as legged_gym does."""

    tracking_ang_vel: float
    """exp(-|w_yaw|)."""
    lin_vel: float
    """|v_x - v_x^target| (negative coefficient)."""
    alive: float
    """1 per step."""
    energy: float
    """sum_j (tau_j qdot_j)^2, mean over physics substeps (the paper's "torque squared")."""
    dof_pos_limits: float
    """sum_j excess of q_j beyond the soft joint range."""
    torque_limits: float
    """sum_j max(|tau_j| - tau_lim, 0) of the applied torque."""
    guideline: float = 0.0
    """exp(-||x - g_i||) towards the current guideline target (wall-jump)."""
    torque_limit: float = 0.0
    """Limit (N m) of torque_limits on the applied torque; 0 takes the actuator clamp (the env's torque_limit)."""
    soft_dof_pos_limit: float = 0.9
    """Fraction of each joint range (about its middle) inside which dof_pos_limits is zero."""
    dof_limit_count: bool = False
    """dof_pos_limits counts the joints outside the soft range instead of summing their excess (the authors'
    code, `exceed_dof_pos_limits`; with their soft limit 0.01 nearly every joint counts, a per-step cost)."""
    dt_scaling: bool = True
    """Multiply every coefficient by the policy dt (0.02 s)."""


@dataclass(frozen=True)
class Course:
    """A parkour course: geometry, commands, spawn, terminations, rewards and skill settings."""

    name: str
    path: Path
    description: str
    block_length: float
    track_width: float
    obstacle_offset: float
    obstacle: Obstacle
    command_vx: tuple[float, float]
    eval_command_vx: float
    spawn_x: tuple[float, float]
    spawn_y: tuple[float, float]
    eval_spawn_x: float
    spawn_z: float
    start_base_vel: float
    """Training episodes start with base linear and angular velocities U[-v, v] (m/s, rad/s), as legged_gym."""
    start_joint_vel: float
    """Training episodes start with joint velocities U[-v, v] (rad/s), as legged_gym."""
    episode_length_s: float
    sidewall_height: float
    sidewall_thickness: float
    terminations: Terminations
    rewards: RewardScales
    diversity_dims: tuple[int, ...]
    diversity_weight_init: float
    diversity_weight_max: float
    diversity_reward_scale: dict[str, float]
    guideline: tuple[tuple[float, float, float], ...] = ()
    guideline_reach: float = 0.0
    nconmax: int = 48
    njmax: int = 204
    observe_base_x: bool = True
    """The observation's base x is the distance from the track start (the paper's base position); false observes
    0 there (and no noise), so that what a policy does at an obstacle cannot hang on where it is on the track, only
    on the obstacle features."""
    evaluation_course: str = ""
    """The course (name or file) that `sdax evaluate-skills`, the evaluations during training and `sdax render`
    use for runs trained on this one (`evaluated_on`); '' for this course itself."""

    @property
    def num_obstacles(self) -> int:
        return self.obstacle.count

    @property
    def track_length(self) -> float:
        """Start block, obstacle blocks and the flat blocks between them (m); passing every obstacle means
        x >= this."""
        return self.block_length * (2 + (self.num_obstacles - 1) * self.obstacle.spacing)


# ---------------------------------------------------------------------------------------------
# Loading and validation
# ---------------------------------------------------------------------------------------------

def available_courses() -> list[str]:
    return sorted(p.stem for p in COURSE_DIR.glob("*.toml"))


def course_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml":
        if not p.exists():
            raise CourseError(f"course file {p} does not exist")
        return p
    p = COURSE_DIR / f"{name_or_path}.toml"
    if not p.exists():
        raise CourseError(f"unknown course '{name_or_path}'; available: {', '.join(available_courses())}")
    return p


class _Reader:
    """Typed access to one TOML table, with one-line errors naming the file and the field."""

    def __init__(self, table: dict, path: Path, prefix: str = ""):
        self.table, self.path, self.prefix = table, path, prefix
        self.used: set[str] = set()

    def _fail(self, key: str, what: str) -> CourseError:
        return CourseError(f"{self.path}: field '{self.prefix}{key}' {what}")

    def sub(self, key: str) -> _Reader:
        value = self.table.get(key)
        if not isinstance(value, dict):
            raise self._fail(key, "is missing (a table is required)" if value is None else "must be a table")
        self.used.add(key)
        return _Reader(value, self.path, f"{self.prefix}{key}.")

    def get(self, key, kind, default=..., positive=False, nonneg=False):
        if key not in self.table:
            if default is ...:
                raise self._fail(key, f"is missing ({kind.__name__} required)")
            return default
        self.used.add(key)
        value = self.table[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise self._fail(key, f"must be {kind.__name__}, got {type(value).__name__} {value!r}")
        if kind is float and not math.isfinite(value):
            raise self._fail(key, f"must be finite, got {value}")
        if positive and value <= 0:
            raise self._fail(key, f"must be > 0, got {value}")
        if nonneg and value < 0:
            raise self._fail(key, f"must be >= 0, got {value}")
        return value

    def pair(self, key):
        value = self.get(key, list)
        if len(value) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self._fail(key, f"must be a list of two numbers, got {value!r}")
        lo, hi = float(value[0]), float(value[1])
        if lo > hi:
            raise self._fail(key, f"must be [low, high] with low <= high, got {value!r}")
        return lo, hi

    def check_unknown(self, allowed_tables=()):
        unknown = set(self.table) - self.used - set(allowed_tables)
        if unknown:
            key = sorted(unknown)[0]
            raise self._fail(key, "is not a known field")


OBSTACLE_FIELDS = {
    "leap": ("length", "depth"),
    "climb": ("height",),
    "crawl": ("height", "depth", "thickness"),
    "wall": ("height", "depth"),
}


def load_course(name_or_path: str | Path) -> Course:
    """Read and validate a course file; raises CourseError with one line naming file and field."""
    path = course_path(name_or_path)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CourseError(f"{path}: not valid TOML ({exc})") from None
    r = _Reader(raw, path)

    o = r.sub("obstacle")
    kind = o.get("kind", str)
    if kind not in OBSTACLE_FIELDS:
        raise o._fail("kind", f"is '{kind}', allowed: {', '.join(OBSTACLE_FIELDS)}")
    dims = {f: o.get(f, float, positive=True) for f in OBSTACLE_FIELDS[kind]}
    obstacle = Obstacle(kind=kind, count=o.get("count", int, positive=True),
                        spacing=o.get("spacing", int, 1, positive=True), **dims)
    o.check_unknown()

    t = r.sub("terminations")
    terminations = Terminations(
        roll=t.get("roll", float, positive=True),
        pitch=t.get("pitch", float, positive=True),
        z_low=t.get("z_low", float),
        z_high=t.get("z_high", float, positive=True),
        out_of_track=t.get("out_of_track", float, positive=True),
        trunk_contact=t.get("trunk_contact", bool, True),
    )
    t.check_unknown()

    w = r.sub("rewards")
    rewards = RewardScales(
        tracking_ang_vel=w.get("tracking_ang_vel", float),
        lin_vel=w.get("lin_vel", float),
        alive=w.get("alive", float),
        energy=w.get("energy", float),
        dof_pos_limits=w.get("dof_pos_limits", float),
        torque_limits=w.get("torque_limits", float),
        guideline=w.get("guideline", float, 0.0),
        torque_limit=w.get("torque_limit", float, 0.0, nonneg=True),
        soft_dof_pos_limit=w.get("soft_dof_pos_limit", float, 0.9, positive=True),
        dof_limit_count=w.get("dof_limit_count", bool, False),
        dt_scaling=w.get("dt_scaling", bool, True),
    )
    w.check_unknown()

    s = r.sub("skill")
    dims_list = s.get("diversity_dims", list)
    if not dims_list or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < 64 for i in dims_list):
        raise s._fail("diversity_dims",
                      f"must be a non-empty list of observation indices in [0, 64), got {dims_list!r}")
    scale_table = s.sub("diversity_reward_scale")
    scales = {k: scale_table.get(k, float, nonneg=True) for k in list(scale_table.table)}
    weight_init = s.get("diversity_weight_init", float, nonneg=True)
    weight_max = s.get("diversity_weight_max", float, nonneg=True)
    if weight_init > weight_max:
        raise s._fail("diversity_weight_init", f"({weight_init}) must not exceed diversity_weight_max ({weight_max})")
    s.check_unknown()

    guideline = ()
    reach = 0.0
    if "guideline" in raw:
        g = r.sub("guideline")
        pts = g.get("points", list)
        if not pts or not all(isinstance(p, list) and len(p) == 3 for p in pts):
            raise g._fail("points", "must be a non-empty list of [x, y, z] points")
        guideline = tuple(tuple(float(v) for v in p) for p in pts)
        reach = g.get("reach", float, positive=True)
        g.check_unknown()

    course = Course(
        name=r.get("name", str),
        path=path,
        description=r.get("description", str, ""),
        block_length=r.get("block_length", float, positive=True),
        track_width=r.get("track_width", float, positive=True),
        obstacle_offset=r.get("obstacle_offset", float, 0.025, nonneg=True),
        obstacle=obstacle,
        command_vx=r.pair("command_vx"),
        eval_command_vx=r.get("eval_command_vx", float),
        spawn_x=r.pair("spawn_x"),
        spawn_y=r.pair("spawn_y"),
        eval_spawn_x=r.get("eval_spawn_x", float),
        spawn_z=r.get("spawn_z", float, 0.32, positive=True),
        start_base_vel=r.get("start_base_vel", float, 0.0, nonneg=True),
        start_joint_vel=r.get("start_joint_vel", float, 0.0, nonneg=True),
        episode_length_s=r.get("episode_length_s", float, positive=True),
        sidewall_height=r.get("sidewall_height", float, 0.0, nonneg=True),
        sidewall_thickness=r.get("sidewall_thickness", float, 0.1, positive=True),
        terminations=terminations,
        rewards=rewards,
        diversity_dims=tuple(dims_list),
        diversity_weight_init=weight_init,
        diversity_weight_max=weight_max,
        diversity_reward_scale=scales,
        guideline=guideline,
        guideline_reach=reach,
        nconmax=r.get("nconmax", int, Course.nconmax, positive=True),  # the dataclass's defaults, kept in one place
        njmax=r.get("njmax", int, Course.njmax, positive=True),
        observe_base_x=r.get("observe_base_x", bool, True),
        evaluation_course=r.get("evaluation_course", str, ""),
    )
    r.check_unknown()
    if course.obstacle_offset >= course.block_length:
        raise r._fail("obstacle_offset", f"must be shorter than block_length ({course.block_length})")
    span = course.obstacle_offset + max(obstacle.length, obstacle.depth if kind != "leap" else 0.0)
    if span >= course.block_length:
        raise o._fail("length" if kind == "leap" else "depth", f"does not fit in a block of {course.block_length} m")
    if not course.spawn_x[1] < course.block_length:
        raise r._fail("spawn_x", "must lie inside the starting block")
    if obstacle.spacing > 1 and course.block_length <= ENGAGE_AHEAD:
        raise o._fail("spacing", f"needs block_length above {ENGAGE_AHEAD} m (the flat blocks' look-ahead)")
    if course.evaluation_course:
        try:
            course_path(course.evaluation_course)
        except CourseError as exc:
            raise r._fail("evaluation_course", f"names no course ({exc})") from None
    return course


# ---------------------------------------------------------------------------------------------
# Geometry: obstacle kinds are builder functions
# ---------------------------------------------------------------------------------------------

@dataclass
class Layout:
    """What the builders produce: terrain boxes and per-obstacle arrays the kernels read."""

    boxes: list = field(default_factory=list)      # (name, center xyz, half sizes, rgba)
    obstacles: list = field(default_factory=list)  # [x_start, x_end, type_id, property_0, property_1]
    ground: list = field(default_factory=list)     # [x_start, x_end, top z] walkable ground segments
    floor_z: float = -1.0


GROUND_RGBA = (0.55, 0.6, 0.55, 1.0)
OBSTACLE_RGBA = (0.8, 0.45, 0.3, 1.0)


def _build_leap(course: Course, x0: float, level: float, lay: Layout) -> float:
    ob = course.obstacle
    a, b = x0 + course.obstacle_offset, x0 + course.obstacle_offset + ob.length
    lay.ground += [[x0, a, level], [b, x0 + course.block_length, level]]
    lay.obstacles.append([a, b, OBSTACLE_IDS["leap"], ob.length, ob.depth])
    lay.floor_z = min(lay.floor_z, level - ob.depth)
    return level


def _build_climb(course: Course, x0: float, level: float, lay: Layout) -> float:
    ob = course.obstacle
    a = x0 + course.obstacle_offset
    lay.ground += [[x0, a, level], [a, x0 + course.block_length, level + ob.height]]
    lay.obstacles.append([a, x0 + course.block_length, OBSTACLE_IDS["climb"], 0.1, ob.height])
    return level + ob.height  # climbs stack into a staircase


def _build_crawl(course: Course, x0: float, level: float, lay: Layout) -> float:
    ob = course.obstacle
    a = x0 + course.obstacle_offset
    lay.ground.append([x0, x0 + course.block_length, level])
    half_y = course.track_width / 2
    center = (a + ob.depth / 2, 0.0, level + ob.height + ob.thickness / 2)
    half = (ob.depth / 2, half_y, ob.thickness / 2)
    lay.boxes.append((f"crawl_bar_{len(lay.obstacles)}", center, half, OBSTACLE_RGBA))
    lay.obstacles.append([a, a + ob.depth, OBSTACLE_IDS["crawl"], ob.depth, ob.height])
    return level


def _build_wall(course: Course, x0: float, level: float, lay: Layout) -> float:
    ob = course.obstacle
    a = x0 + course.obstacle_offset
    lay.ground.append([x0, x0 + course.block_length, level])
    center = (a + ob.depth / 2, 0.0, level + ob.height / 2)
    half = (ob.depth / 2, course.track_width / 2, ob.height / 2)
    lay.boxes.append((f"wall_{len(lay.obstacles)}", center, half, OBSTACLE_RGBA))
    lay.obstacles.append([a, a + ob.depth, OBSTACLE_IDS["wall"], ob.depth, ob.height])
    return level


OBSTACLE_BUILDERS = {"leap": _build_leap, "climb": _build_climb, "crawl": _build_crawl, "wall": _build_wall}


def layout_course(course: Course) -> Layout:
    """Lay out the track: ground segments (merged where contiguous), obstacle boxes, obstacle arrays."""
    lay = Layout()
    L = course.block_length
    lay.ground.append([-BACKSTOP, L, 0.0])  # ground behind the spawn too: no falling off the back
    level = 0.0
    for i in range(course.num_obstacles):
        x0 = L * (1 + i * course.obstacle.spacing)
        level = OBSTACLE_BUILDERS[course.obstacle.kind](course, x0, level, lay)
        if i == course.num_obstacles - 1:
            break
        # the flat blocks up to the next obstacle, seen as walk blocks until ENGAGE_AHEAD before the next block
        # (the authors' start blocks)
        for flat in (x0 + k * L for k in range(1, course.obstacle.spacing)):
            lay.ground.append([flat, flat + L, level])
            lay.obstacles.append([flat, flat + L - ENGAGE_AHEAD, OBSTACLE_IDS["walk"], 0.0, 0.0])
    end = course.track_length
    lay.ground.append([end, end + RUNOUT_BLOCKS * L, level])
    merged: list = []
    for seg in lay.ground:
        if merged and abs(merged[-1][1] - seg[0]) < 1e-9 and abs(merged[-1][2] - seg[2]) < 1e-9:
            merged[-1][1] = seg[1]
        elif seg[1] - seg[0] > 1e-9:
            merged.append(list(seg))
    lay.ground = merged
    lay.floor_z = min(lay.floor_z, -1.0)
    half_y = course.track_width / 2
    for i, (x_start, x_end, top) in enumerate(lay.ground):
        bottom = lay.floor_z - 0.1
        center = ((x_start + x_end) / 2, 0.0, (top + bottom) / 2)
        lay.boxes.insert(i, (f"ground_{i}", center, ((x_end - x_start) / 2, half_y, (top - bottom) / 2), GROUND_RGBA))
    if course.sidewall_height > 0:
        top = max(seg[2] for seg in lay.ground) + course.sidewall_height
        bottom = lay.floor_z - 0.1
        half_x = (end + RUNOUT_BLOCKS * L) / 2
        t = course.sidewall_thickness
        for side, sign in (("left", 1), ("right", -1)):
            center = (half_x, sign * (half_y + t / 2), (top + bottom) / 2)
            lay.boxes.append((f"sidewall_{side}", center, (half_x, t / 2, (top - bottom) / 2), (0.5, 0.5, 0.55, 0.4)))
    return lay


@dataclass
class Scene:
    """A compiled scene plus the per-course arrays the device kernels read."""

    course: Course
    model: mujoco.MjModel
    spec: mujoco.MjSpec
    layout: Layout
    obstacles: np.ndarray   # (num_obstacles, 5) float32: x_start, x_end, type id, property 0, property 1
    guideline: np.ndarray   # (num_points, 3) float32 (empty when the course has none)
    trunk_geoms: np.ndarray  # (k,) int32 geom ids whose terrain contact ends an episode
    terrain_geoms: np.ndarray  # (k,) int32
    default_qpos: np.ndarray   # (12,) default joint angles
    trunk_half_length: float   # half the trunk box's length along x (m)


# Default joint angles per leg (hip, thigh, calf), as in legged_gym's A1: left hips +0.1, right -0.1,
# front thighs 0.8, rear thighs 1.0, calves -1.5. Order FR, FL, RR, RL.
DEFAULT_JOINT_POS = np.array([-0.1, 0.8, -1.5, 0.1, 0.8, -1.5, -0.1, 1.0, -1.5, 0.1, 1.0, -1.5])


def build_scene(course: Course, robot: str = "a1") -> Scene:
    """Robot file + course -> one compiled MjModel and the per-course arrays."""
    robot_path = ROBOT_DIR / f"{robot}.xml"
    if not robot_path.exists():
        names = ", ".join(sorted(p.stem for p in ROBOT_DIR.glob("*.xml")))
        raise CourseError(f"unknown robot '{robot}'; available: {names}")
    spec = mujoco.MjSpec.from_file(str(robot_path))
    lay = layout_course(course)
    world = spec.worldbody
    world.add_light(name="sun", pos=[course.track_length / 2, 0, 5], dir=[0, 0, -1],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], pos=[0, 0, lay.floor_z],
                   contype=TERRAIN_CONTYPE, conaffinity=TERRAIN_CONAFFINITY, rgba=[0.3, 0.3, 0.35, 1])
    for name, center, half, rgba in lay.boxes:
        world.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), pos=list(center),
                       contype=TERRAIN_CONTYPE, conaffinity=TERRAIN_CONAFFINITY, rgba=list(rgba))
    qpos = np.zeros(19)
    qpos[:3] = (course.eval_spawn_x, 0.0, course.spawn_z)
    qpos[3] = 1.0
    qpos[7:] = DEFAULT_JOINT_POS
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=DEFAULT_JOINT_POS.tolist())
    model = spec.compile()
    model.opt.timestep = 0.005

    def geom_id(name: str) -> int:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid < 0:
            raise CourseError(f"{robot_path}: geom '{name}' is missing")
        return gid

    trunk = np.array([geom_id("trunk_box"), geom_id("imu_box")], dtype=np.int32)
    terrain = np.array([i for i in range(model.ngeom) if model.geom_contype[i] == TERRAIN_CONTYPE
                        and model.geom_bodyid[i] == 0], dtype=np.int32)
    return Scene(
        course=course, model=model, spec=spec, layout=lay,
        obstacles=np.asarray(lay.obstacles, dtype=np.float32).reshape(-1, 5),
        guideline=np.asarray(course.guideline, dtype=np.float32).reshape(-1, 3),
        trunk_geoms=trunk, terrain_geoms=terrain, default_qpos=DEFAULT_JOINT_POS.copy(),
        trunk_half_length=float(model.geom_size[geom_id("trunk_box"), 0]),
    )


def configure_actuators(model: mujoco.MjModel, kp: float, kd: float, torque_limit: float) -> None:
    """PD position servos: tau = kp (q_target - q) - kd qdot, clamped to +-torque_limit; 0.005 s physics step."""
    model.opt.timestep = 0.005
    model.actuator_gainprm[:, 0] = kp
    model.actuator_biasprm[:, 1] = -kp
    model.actuator_biasprm[:, 2] = -kd
    model.actuator_forcelimited[:] = 1
    model.actuator_forcerange[:] = (-torque_limit, torque_limit)


def evaluated_on(course: str | Path | Course) -> Course:
    """The course on which runs trained on `course` are evaluated (and rendered): its evaluation_course, else
    itself."""
    course = course if isinstance(course, Course) else load_course(course)
    return load_course(course.evaluation_course) if course.evaluation_course else course


def obstacles_passed(x: np.ndarray, course: Course) -> np.ndarray:
    """The authors' evaluation count: clip(floor(x / block_length) - 1, 0, n), x from the track start; with
    obstacles `spacing` blocks apart, clip(floor((floor(x / block_length) - 2) / spacing) + 1, 0, n)."""
    blocks = np.floor(np.asarray(x) / course.block_length)
    return np.clip(np.floor((blocks - 2) / course.obstacle.spacing) + 1, 0, course.num_obstacles)


def describe(course: Course, scene: Scene | None = None) -> list[tuple[str, str]]:
    """Rows for `sdax course show`."""
    ob = course.obstacle
    dims = ", ".join(f"{f} {getattr(ob, f):g} m" for f in OBSTACLE_FIELDS[ob.kind])
    rows = [
        ("file", str(course.path)),
        ("description", course.description),
        ("track", f"{course.track_width:g} m wide, blocks of {course.block_length:g} m, "
                  f"{course.track_length:g} m to pass all obstacles"),
        ("obstacles", f"{ob.count} x {ob.kind} ({dims})" + (f", one every {ob.spacing} blocks" * (ob.spacing > 1))),
        ("command vx", f"train U{list(course.command_vx)} m/s, evaluate {course.eval_command_vx:g} m/s"),
        ("spawn", f"x U{list(course.spawn_x)}, y U{list(course.spawn_y)}, evaluate x {course.eval_spawn_x:g}"),
        ("start velocities", f"base U[-{course.start_base_vel:g}, {course.start_base_vel:g}], "
                             f"joints U[-{course.start_joint_vel:g}, {course.start_joint_vel:g}] (training)"),
        ("episode", f"{course.episode_length_s:g} s"),
        ("terminations", f"roll {course.terminations.roll:g}, pitch {course.terminations.pitch:g}, "
                         f"z in [{course.terminations.z_low:g}, {course.terminations.z_high:g}], "
                         f"out of track {course.terminations.out_of_track:g}"),
        ("diversity input", f"observation dims {list(course.diversity_dims)}"),
        ("diversity weight", f"initial {course.diversity_weight_init:g}, max {course.diversity_weight_max:g}"),
        ("diversity scale", ", ".join(f"{k} {v:g}" for k, v in course.diversity_reward_scale.items())),
    ]
    if not course.observe_base_x:
        rows.append(("observation", "base x observed as 0 (observe_base_x = false)"))
    if course.evaluation_course:
        rows.append(("evaluated on", course.evaluation_course))
    if course.guideline:
        rows.append(("guideline", f"{len(course.guideline)} points, reach {course.guideline_reach:g} m"))
    if scene is not None:
        m = scene.model
        rows.append(("scene", f"{m.ngeom} geoms ({len(scene.terrain_geoms)} terrain), {m.nbody} bodies, "
                              f"nq {m.nq}, nu {m.nu}, total mass {m.body_mass.sum():.3f} kg"))
        for x0, x1, kind, p0, p1 in scene.obstacles:
            rows.append(("obstacle", f"x {x0:.3f}..{x1:.3f} type {int(kind)} properties ({p0:g}, {p1:g})"))
    return rows
