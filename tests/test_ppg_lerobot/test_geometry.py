import numpy as np
import pytest

from ppg_lerobot.geometry import (
    CameraModel,
    WorkspaceMap,
    board_lookup,
    capsule_footprint,
    make_workspace_maps,
    top_down_lookup,
)


def looking_down(height=1.0, size=64, f=60.0) -> CameraModel:
    """A camera `height` above the workspace origin, looking straight down (image up = workspace +y)."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical z points down, image y points to -y
    pose[2, 3] = height
    return CameraModel(size, size, f, f, (size - 1) / 2, (size - 1) / 2, pose)


def test_project_backproject_roundtrip():
    cam = looking_down()
    points = np.array([[0.1, -0.2, 0.0], [0.0, 0.0, 0.3], [-0.3, 0.25, 0.1]])
    uv, z = cam.project(points)
    depth = np.zeros((cam.height, cam.width), dtype=np.float32)
    u, v = np.rint(uv).astype(int).T
    depth[v, u] = z
    back = cam.backproject(depth)[v, u]
    assert np.allclose(back, points, atol=0.01)
    assert np.allclose(z, [1.0, 0.7, 0.9])


def test_map_pixels_and_crops_are_affine():
    wmap = WorkspaceMap(x_min=-0.4, y_min=-0.4, cols=400, rows=400, resolution=0.002, projection="board")
    row, col = wmap.pixel_of(-0.4 + 0.001, 0.4 - 0.001)
    assert (row, col) == pytest.approx((0.0, 0.0))
    x, y = wmap.xy_of(199.5, 199.5)
    assert (x, y) == pytest.approx((0.0, 0.0))
    assert wmap.rect_mask(-0.1, 0.1, -0.1, 0.1).sum() == 100 * 100
    with pytest.raises(ValueError, match="projection"):
        WorkspaceMap(0, 0, 1, 1, 0.1, projection="sideways")


def test_board_rectification_puts_plane_points_on_their_pixels():
    cam = looking_down(size=128, f=120.0)
    wmap = WorkspaceMap(x_min=-0.2, y_min=-0.2, cols=40, rows=40, resolution=0.01, projection="board")
    lookup = board_lookup(cam, wmap)
    assert lookup.hit.all()
    # a camera image whose pixel value encodes where on the plane it looks
    _, u = np.mgrid[0:128, 0:128]
    x = (u - cam.cx) / cam.fx
    rgb = np.zeros((128, 128, 3), dtype=np.uint8)
    rgb[..., 0] = np.clip((x + 0.5) * 255, 0, 255)
    depth = np.ones((128, 128), dtype=np.float32)
    maps, _ = make_workspace_maps(rgb, depth, cam, wmap)
    expected_x, _ = wmap.xy_of(np.zeros(40), np.arange(40))
    assert np.allclose(maps.rgb[0, :, 0], np.clip((expected_x + 0.5) * 255, 0, 255), atol=3)
    assert np.allclose(maps.height, 0.0, atol=1e-6) and maps.valid.all()


def test_top_down_splat_keeps_the_highest_point():
    wmap = WorkspaceMap(x_min=0.0, y_min=0.0, cols=2, rows=1, resolution=0.1, projection="top_down")
    points = np.array([[[0.05, 0.05, 0.1], [0.06, 0.05, 0.3], [0.15, 0.05, 0.2], [0.5, 0.5, 9.0]]])
    lookup = top_down_lookup(points, np.ones((1, 4), dtype=bool), wmap)
    assert lookup.hit.all()
    assert lookup.source.tolist() == [[1, 2]]  # the 30 cm point wins its cell; the far point is off-map


def test_top_down_splat_matches_a_per_cell_search_with_ties_and_unusable_points():
    wmap = WorkspaceMap(x_min=0.0, y_min=0.0, cols=5, rows=4, resolution=0.1, projection="top_down")
    rng = np.random.default_rng(3)
    n = 3000
    points = np.stack([rng.uniform(-0.05, 0.55, n), rng.uniform(-0.05, 0.45, n), rng.integers(0, 4, n) / 10], axis=1)
    usable = rng.random(n) > 0.3
    lookup = top_down_lookup(points[None], usable[None], wmap)
    row, col, inside = wmap.cells_of(points[:, 0], points[:, 1])
    for r in range(wmap.rows):
        for c in range(wmap.cols):
            here = np.flatnonzero(usable & inside & (row == r) & (col == c))
            assert lookup.hit[r, c] == (here.size > 0)
            if here.size:  # the highest point, and of equally high ones the last in the image
                assert lookup.source[r, c] == here[points[here, 2] == points[here, 2].max()].max()


def test_height_depth_roundtrip_marks_invalid_as_zero():
    wmap = WorkspaceMap(0, 0, 3, 1, 0.1, "board", depth_plane=1.0)
    height = np.array([[0.0, 0.25, 0.5]], dtype=np.float32)
    valid = np.array([[True, False, True]])
    depth = wmap.height_to_depth(height, valid)
    assert depth.tolist() == [[1.0, 0.0, 0.5]]
    h, v = wmap.depth_to_height(depth)
    assert v.tolist() == valid.tolist() and np.allclose(h[v], height[valid])
    # LeRobot's depth codec decodes a stored 0 as its 1 cm floor; that is still "no reading"
    assert not wmap.depth_to_height(np.array([[0.01]]))[1].any()
    with pytest.raises(ValueError, match="virtual depth plane"):
        wmap.height_to_depth(np.array([[1.5]]), np.array([[True]]))


def test_bad_frames_are_named():
    cam = looking_down(size=16)
    wmap = WorkspaceMap(-0.1, -0.1, 4, 4, 0.05, "top_down")
    rgb = np.zeros((16, 16, 3), dtype=np.uint8)
    depth = np.ones((16, 16), dtype=np.float32)
    bad = depth.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN at 1 pixels"):
        make_workspace_maps(rgb, bad, cam, wmap)
    with pytest.raises(ValueError, match="missing"):
        make_workspace_maps(rgb, None, cam, wmap)
    with pytest.raises(ValueError, match="Depth image must be"):
        make_workspace_maps(rgb, depth[:8], cam, wmap)
    with pytest.raises(ValueError, match="negative"):
        make_workspace_maps(rgb, -depth, cam, wmap)
    maps, _ = make_workspace_maps(rgb, (depth * 1000).astype(np.uint16), cam, wmap)  # millimetres
    assert np.allclose(maps.height[maps.valid], 0.0, atol=1e-3)


def test_capsule_footprint_covers_the_projected_stick():
    cam = looking_down(size=64, f=60.0)
    mask = capsule_footprint(cam, np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.2, 0.5]), radius=0.01)
    uv, _ = cam.project(np.array([[0.0, 0.1, 0.5]]))
    assert mask[int(round(uv[0, 1])), int(round(uv[0, 0]))]
    assert 0 < mask.mean() < 0.2


def test_a_stick_reaching_the_lens_covers_the_image_instead_of_failing():
    # the tool's top passing 0.01 mm below the camera once crashed OpenCV (a brush wider than it allows)
    cam = looking_down(height=1.0, size=64, f=60.0)
    mask = capsule_footprint(cam, np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 0.99999]), radius=0.02)
    assert mask.all()


def test_camera_calibration_file_roundtrip(tmp_path):
    cam = looking_down()
    path = tmp_path / "camera.json"
    cam.save(path)
    loaded = CameraModel.load(path)
    assert loaded.to_dict() == cam.to_dict()
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        CameraModel.load(path)
    path.write_text('{"width": 3}')
    with pytest.raises(ValueError, match="missing"):
        CameraModel.load(path)
