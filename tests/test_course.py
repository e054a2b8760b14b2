"""Courses: every file compiles, its geometry measures what the file says, bad files give one line."""

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sdax.course import (
    ENGAGE_AHEAD,
    OBSTACLE_IDS,
    CourseError,
    available_courses,
    build_scene,
    evaluated_on,
    load_course,
    obstacles_passed,
)

LEAP = Path(__file__).resolve().parents[1] / "courses" / "leap.toml"


def _boxes(model, prefix):
    out = []
    for i in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or ""
        if name.startswith(prefix):
            out.append((model.geom_pos[i].copy(), model.geom_size[i].copy()))
    return sorted(out, key=lambda b: b[0][0])


def test_every_course_compiles():
    names = available_courses()
    assert {"leap", "climb", "crawl", "walljump"} <= set(names)
    for name in names:
        scene = build_scene(load_course(name))
        assert scene.model.nu == 12
        kinds = scene.obstacles[:, 2]  # the obstacles, and the flat blocks between spaced ones (walk)
        assert (kinds != OBSTACLE_IDS["walk"]).sum() == load_course(name).num_obstacles


def test_njmax_holds_every_contact_and_joint_limit():
    # a world with all nconmax contacts in (pyramidal cone: 2 * (condim - 1) rows each) and every joint at its
    # limit must fit, or a 4096-world run can stop late with a constraint overflow (seed 2's fine-tune at 450)
    for name in available_courses():
        course = load_course(name)
        model = build_scene(course).model
        assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        rows_per_contact = 2 * (int(model.geom_condim.max()) - 1)
        assert course.njmax >= rows_per_contact * course.nconmax + int(model.jnt_limited.sum()), name


def test_leap_gaps_measure_48cm():
    scene = build_scene(load_course("leap"))
    ground = _boxes(scene.model, "ground_")
    tops = [(p[0] - s[0], p[0] + s[0], p[2] + s[2]) for p, s in ground]
    gaps = [tops[i + 1][0] - tops[i][1] for i in range(len(tops) - 1)]
    assert len(gaps) == 3
    np.testing.assert_allclose(gaps, 0.48, atol=1e-6)
    np.testing.assert_allclose([t[2] for t in tops], 0.0, atol=1e-6)
    # the pit floor lies 0.6 m below the track
    floor = scene.model.geom_pos[mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")]
    assert floor[2] == pytest.approx(-1.0)  # the deepest of pit (-0.6) and the default floor (-1)
    assert scene.obstacles[0, 0] == pytest.approx(2.025)


def test_climb_platforms_stack_by_25cm():
    scene = build_scene(load_course("climb"))
    tops = [p[2] + s[2] for p, s in _boxes(scene.model, "ground_")]
    np.testing.assert_allclose(np.diff(tops), 0.25, atol=1e-6)
    assert tops[-1] == pytest.approx(0.75)


def test_crawl_bar_bottom_at_29cm():
    scene = build_scene(load_course("crawl"))
    bars = _boxes(scene.model, "crawl_bar_")
    assert len(bars) == 3
    for pos, size in bars:
        assert pos[2] - size[2] == pytest.approx(0.29, abs=1e-6)
        assert 2 * size[1] == pytest.approx(1.6)


def test_walljump_has_guideline():
    course = load_course("walljump")
    scene = build_scene(course)
    assert scene.guideline.shape == (len(course.guideline), 3)
    assert course.guideline_reach > 0
    assert len(_boxes(scene.model, "wall_")) == 1


def test_robot_matches_reference_numbers():
    m = build_scene(load_course("leap")).model
    assert m.body_mass.sum() == pytest.approx(12.454, abs=1e-6)
    bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    for leg, sx, sy in (("FR", 1, -1), ("FL", 1, 1), ("RR", -1, -1), ("RL", -1, 1)):
        np.testing.assert_allclose(m.body_pos[bid(f"{leg}_hip")], (0.183 * sx, 0.047 * sy, 0), atol=1e-9)
        np.testing.assert_allclose(m.body_pos[bid(f"{leg}_thigh")], (0, 0.08505 * sy, 0), atol=1e-9)
        np.testing.assert_allclose(m.body_pos[bid(f"{leg}_calf")], (0, 0, -0.2), atol=1e-9)  # thigh length
        np.testing.assert_allclose(m.body_pos[bid(f"{leg}_foot")], (0, 0, -0.2), atol=1e-9)  # calf length
    ranges = m.jnt_range[1:]
    np.testing.assert_allclose(ranges[0::3], [[-0.802851, 0.802851]] * 4, atol=1e-6)
    np.testing.assert_allclose(ranges[1::3], [[-1.0472, 4.18879]] * 4, atol=1e-6)
    np.testing.assert_allclose(ranges[2::3], [[-2.69653, -0.916298]] * 4, atol=1e-6)
    assert m.opt.timestep == pytest.approx(0.005)


def test_obstacles_passed_formula():
    course = load_course("leap")  # blocks of 2 m, 3 obstacles
    x = np.array([0.5, 3.9, 4.1, 6.0, 7.99, 8.0, 20.0, -1.0])
    np.testing.assert_array_equal(obstacles_passed(x, course), [0, 0, 1, 2, 2, 3, 3, 0])


def test_spaced_leap_is_the_authors_training_terrain():
    """leap_spaced: a 48 cm gap every 4 m (gap block, flat block), the flat blocks observed as walk blocks until
    ENGAGE_AHEAD before the next gap block, the count of passed gaps over the longer track, evaluated on leap_x
    (the paper's track, observing x as leap_spaced does)."""
    course = load_course("leap_spaced")
    assert course.evaluation_course == "leap_x" and course.num_obstacles == 7 and course.obstacle.spacing == 2
    assert evaluated_on(course).name == evaluated_on("leap_x").name == "leap_x"
    assert course.observe_base_x and evaluated_on(course).observe_base_x and not load_course("leap").observe_base_x
    assert course.track_length == pytest.approx(2.0 * (2 + 6 * 2))
    scene = build_scene(course)
    gaps = scene.obstacles[scene.obstacles[:, 2] == OBSTACLE_IDS["leap"]]
    np.testing.assert_allclose(gaps[:, 0], 2.025 + 4.0 * np.arange(7), atol=1e-5)
    np.testing.assert_allclose(gaps[:, 1] - gaps[:, 0], 0.48, atol=1e-5)
    walks = scene.obstacles[scene.obstacles[:, 2] == OBSTACLE_IDS["walk"]]
    np.testing.assert_allclose(walks[:, 0], 4.0 + 4.0 * np.arange(6), atol=1e-5)
    np.testing.assert_allclose(walks[:, 1], walks[:, 0] + 2.0 - ENGAGE_AHEAD, atol=1e-5)
    assert np.all(np.diff(scene.obstacles[:, 0]) > 0)  # in track order: the observation takes the first ahead
    tops = [(p[0] - s[0], p[0] + s[0]) for p, s in _boxes(scene.model, "ground_")]
    np.testing.assert_allclose([tops[i + 1][0] - tops[i][1] for i in range(len(tops) - 1)], 0.48, atol=1e-5)
    # gap i lies in block 1 + 2 i and counts once x is past that block
    x = np.array([0.5, 3.99, 4.01, 7.99, 8.01, 12.5, 27.9, 28.1, 40.0])
    np.testing.assert_array_equal(obstacles_passed(x, course), [0, 0, 1, 1, 2, 3, 6, 7, 7])


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("edit, field", [
    (("length = 0.48", ""), "obstacle.length"),                      # missing field
    (("length = 0.48", 'length = "wide"'), "obstacle.length"),       # wrong type
    (("length = 0.48", "length = -0.48"), "obstacle.length"),        # negative size
    (('kind = "leap"', 'kind = "lava"'), "obstacle.kind"),           # unknown obstacle kind
    (("block_length = 2.0", "block_length = 0"), "block_length"),
    (("roll = 0.4", "roll = 0.4\nbogus = 1"), "terminations.bogus"),  # unknown field
    (("diversity_dims = [6]", "diversity_dims = [99]"), "skill.diversity_dims"),
    (("count = 3", "count = 3\nspacing = 0"), "obstacle.spacing"),
    (('name = "leap"', 'name = "leap"\nevaluation_course = "lava"'), "evaluation_course"),
    (("observe_base_x = false", 'observe_base_x = "no"'), "observe_base_x"),  # must be true or false
])
def test_bad_course_file_one_line_error(tmp_path, edit, field):
    text = LEAP.read_text()
    assert edit[0] in text
    path = _write(tmp_path, text.replace(edit[0], edit[1], 1))
    with pytest.raises(CourseError) as info:
        load_course(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message and f"'{field}'" in message


def test_unknown_course_lists_available():
    with pytest.raises(CourseError, match="available: .*leap"):
        load_course("lava")


def test_not_toml(tmp_path):
    with pytest.raises(CourseError, match="not valid TOML"):
        load_course(_write(tmp_path, "name = "))


def test_course_track_length():
    c = load_course("leap")
    assert c.track_length == pytest.approx(8.0)
    assert math.isclose(load_course("climb").track_length, 6.4)
