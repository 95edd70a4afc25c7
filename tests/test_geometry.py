import math

import numpy as np
import pytest

from taric.geometry import (
    BASE_FROM_OPTICAL,
    PinholeCamera,
    camera_yaw,
    check_pose,
    forward_camera_pose,
    invert_pose,
    make_pose,
    pose_from_xy_yaw,
    relative_to_camera,
    transform_points,
    wrap_angle,
    yaw_of,
    yaw_to_rotation,
)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


@pytest.fixture
def camera() -> PinholeCamera:
    return PinholeCamera.from_hfov(640, 480, math.radians(90.0))


def test_positional_construction() -> None:
    camera = PinholeCamera(640, 480, 320.0, 310.0, 321.0, 239.0)
    assert (camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy) == (
        640,
        480,
        320,
        310,
        321,
        239,
    )


def test_from_hfov_known_intrinsics(camera: PinholeCamera) -> None:
    assert camera.fx == pytest.approx(320.0)
    assert camera.fy == pytest.approx(320.0)
    assert (camera.cx, camera.cy) == (320.0, 240.0)
    assert camera.hfov_rad == pytest.approx(math.radians(90.0))


def test_project_then_back_project_round_trips(camera: PinholeCamera) -> None:
    rng = np.random.default_rng(0)
    points = np.column_stack(
        [rng.uniform(-20, 20, 500), rng.uniform(-10, 10, 500), rng.uniform(0.5, 200, 500)]
    )
    pixels, in_front = camera.project(points)
    assert in_front.all()
    rays = camera.pixel_to_ray(pixels)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(rays, points / np.linalg.norm(points, axis=1, keepdims=True), atol=1e-12)
    again, _ = camera.project(rays * 7.0)
    np.testing.assert_allclose(again, pixels, atol=1e-9)


def test_principal_point_projects_forward(camera: PinholeCamera) -> None:
    np.testing.assert_allclose(camera.pixel_to_ray([320.0, 240.0]), [0.0, 0.0, 1.0])
    pixel, in_front = camera.project([1.0, -1.0, 1.0])
    assert in_front
    np.testing.assert_allclose(pixel, [640.0, -80.0])


def test_points_behind_are_masked_and_nan(camera: PinholeCamera) -> None:
    pixels, in_front = camera.project(np.array([[0.0, 0.0, -5.0], [0.0, 0.0, 0.0], [1.0, 0.0, 2.0]]))
    np.testing.assert_array_equal(in_front, [False, False, True])
    assert np.isnan(pixels[:2]).all()
    assert np.isfinite(pixels[2]).all()


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((4, 3)), np.zeros((2, 2, 2)), [[np.nan, 1.0]]])
def test_pixel_to_ray_rejects_bad_pixels(camera: PinholeCamera, bad) -> None:
    with pytest.raises(ValueError, match="pixels"):
        camera.pixel_to_ray(bad)


def test_project_rejects_bad_points(camera: PinholeCamera) -> None:
    with pytest.raises(ValueError, match="points_in_cam"):
        camera.project(np.zeros((5, 2)))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"width": 0, "height": 480, "fx": 1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0}, "width"),
        ({"width": 640, "height": 480, "fx": -1.0, "fy": 1.0, "cx": 0.0, "cy": 0.0}, "fx"),
        ({"width": 640, "height": 480, "fx": 1.0, "fy": 1.0, "cx": math.nan, "cy": 0.0}, "cx"),
    ],
)
def test_camera_validates(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        PinholeCamera(**kwargs)


def test_from_hfov_rejects_bad_fov() -> None:
    with pytest.raises(ValueError, match="hfov_rad"):
        PinholeCamera.from_hfov(640, 480, math.pi)


def test_relative_angle_columns_round_trip(camera: PinholeCamera) -> None:
    angles = np.linspace(-0.7, 0.7, 15)
    np.testing.assert_allclose(
        camera.relative_angle_of_pixel_column(camera.column_of_relative_angle(angles)), angles
    )
    assert camera.relative_angle_of_pixel_column(0.0) == pytest.approx(math.radians(45.0))  # left edge


def test_scaled_camera_keeps_fov(camera: PinholeCamera) -> None:
    small = camera.scaled(320, 240)
    assert small.hfov_rad == pytest.approx(camera.hfov_rad)
    assert small.fx == pytest.approx(160.0)


def test_invert_then_compose_is_identity() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        pose = make_pose(random_rotation(rng), rng.normal(size=3) * 10)
        np.testing.assert_allclose(pose @ invert_pose(pose), np.eye(4), atol=1e-12)
        points = rng.normal(size=(5, 3))
        np.testing.assert_allclose(
            transform_points(invert_pose(pose), transform_points(pose, points)), points, atol=1e-12
        )


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        (np.eye(3), "4x4"),
        (np.full((4, 4), np.nan), "finite"),
        (np.diag([2.0, 2.0, 2.0, 1.0]), "rotation"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "rotation"),
        (np.diag([1.0, 1.0 + 2e-6, 1.0, 1.0]), "rotation"),  # |R^T R - I| = 4e-6 > 1e-6
        (np.array([[1.0, 2e-6, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "rotation"),
        (np.diag([1.0, 1.0, 1.0, 2.0]), "bottom row"),
        (np.array([[1.0, 0, 0, np.inf], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), "finite"),
    ],
)
def test_check_pose_rejects(pose, match) -> None:
    with pytest.raises(ValueError, match=match):
        check_pose(pose, "world_from_cam")


def test_check_pose_accepts_rotations_within_the_tolerance() -> None:
    """Orthonormal within 1e-6 (|R^T R - I| entry by entry) and det +1 passes, as float64."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        pose = pose_from_xy_yaw(*rng.normal(size=2), rng.uniform(-4.0, 4.0), rng.normal())
        pose[:3, :3] *= 1.0 + 4e-7
        out = check_pose(pose.tolist())
        assert out.dtype == np.float64 and np.array_equal(out, pose)


def test_check_pose_names_the_value() -> None:
    with pytest.raises(ValueError, match="world_from_base"):
        check_pose(np.zeros((4, 4)), "world_from_base")


def test_optical_frame_convention() -> None:
    # The optical z axis is the base's forward x axis; optical x (right) is base -y; optical y (down) is -z.
    np.testing.assert_allclose(BASE_FROM_OPTICAL @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(BASE_FROM_OPTICAL @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_allclose(BASE_FROM_OPTICAL @ [0, 1, 0], [0, 0, -1])
    assert np.linalg.det(BASE_FROM_OPTICAL) == pytest.approx(1.0)


def test_yaw_helpers() -> None:
    for yaw in np.linspace(-3.0, 3.0, 13):
        base = pose_from_xy_yaw(1.0, 2.0, yaw)
        assert yaw_of(base) == pytest.approx(yaw)
        cam = base.copy()
        cam[:3, :3] = yaw_to_rotation(yaw) @ BASE_FROM_OPTICAL
        assert camera_yaw(cam) == pytest.approx(yaw)
        assert relative_to_camera(yaw + 0.3, cam) == pytest.approx(0.3)


def test_camera_yaw_undefined_when_looking_down() -> None:
    cam = np.eye(4)
    cam[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical z points down
    with pytest.raises(ValueError, match="vertical"):
        camera_yaw(cam)


def test_wrap_angle_range() -> None:
    angles = np.linspace(-20, 20, 1001)
    wrapped = wrap_angle(angles)
    assert np.all(wrapped >= -math.pi) and np.all(wrapped < math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)


def test_forward_camera_pose() -> None:
    from taric.geometry import forward_camera_pose

    cam = forward_camera_pose(pose_from_xy_yaw(2.0, 3.0, 0.5), 0.8)
    np.testing.assert_allclose(cam[:3, 3], [2.0, 3.0, 0.8])
    assert camera_yaw(cam) == pytest.approx(0.5)
    np.testing.assert_allclose(cam[:3, 1], [0.0, 0.0, -1.0], atol=1e-12)  # optical y points down


def test_wrap_angle_of_one_float_is_the_array_form_bit_for_bit() -> None:
    """The scalar path (Python floats) and the array path (numpy) give the same float, signed zeros,
    the ends of [-pi, pi) and non-finite inputs included."""
    rng = np.random.default_rng(7)
    values = np.concatenate(
        [rng.normal(0.0, 10.0, 2000), rng.normal(0.0, 1e6, 200), [0.0, -0.0, math.pi, -math.pi, 2 * math.pi]]
    )
    array = wrap_angle(values)
    for value, expected in zip(values.tolist(), array.tolist(), strict=True):
        got = wrap_angle(value)
        assert type(got) is float and -math.pi <= got < math.pi
        assert got == expected and math.copysign(1.0, got) == math.copysign(1.0, expected)
    with np.errstate(invalid="ignore"):
        assert math.isnan(wrap_angle(math.inf)) and math.isnan(float(wrap_angle(np.array(math.inf))))


def test_planar_and_camera_poses_by_known_answer() -> None:
    pose = pose_from_xy_yaw(1.0, -2.0, math.pi / 2.0, 0.5)
    np.testing.assert_allclose(pose, [[0, -1, 0, 1], [1, 0, 0, -2], [0, 0, 1, 0.5], [0, 0, 0, 1]], atol=1e-15)
    assert pose.dtype == np.float64 and pose.flags.writeable
    cam = forward_camera_pose(pose, 0.8)
    np.testing.assert_allclose(cam[:3, 3], [1.0, -2.0, 1.3])
    np.testing.assert_allclose(cam[:3, 2], [0.0, 1.0, 0.0], atol=1e-15)  # optical axis = base forward
    cam[0, 0] = 5.0  # a fresh array: the cached base_from_cam is not touched
    np.testing.assert_array_equal(forward_camera_pose(pose, 0.8), pose @ forward_camera_pose(np.eye(4), 0.8))
