"""ROS map loading (map_server semantics), resampling, ASCII and random maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from gasbench.errors import GasbenchError
from gasbench.grid import (
    OccupancyGrid,
    from_ascii,
    load_ros_map,
    random_map,
    resample,
    save_ros_map,
    three_by_three_maps,
)


def write_pgm(path: Path, img: np.ndarray, maxval: int = 255, ascii_: bool = False) -> None:
    h, w = img.shape
    if ascii_:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in img)
        path.write_text(f"P2\n# a comment\n{w} {h}\n{maxval}\n{body}\n")
    else:
        dtype = ">u2" if maxval > 255 else "u1"
        path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + img.astype(dtype).tobytes())


def write_yaml(path: Path, image: str, **kw) -> Path:
    meta = {"image": image, "resolution": 0.1, "origin": [1.0, 2.0, 0.0], "negate": 0,
            "occupied_thresh": 0.65, "free_thresh": 0.196, **kw}
    lines = [f"{k}: {v}" for k, v in meta.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


# A 2 x 3 image, top row first: 254 free, 0 occupied, 205 unknown.
IMG = np.array([[254, 0, 205], [254, 254, 0]])


def test_trinary_p5_flips_rows_and_sets_origin(tmp_path):
    write_pgm(tmp_path / "m.pgm", IMG)
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm"))
    assert g.shape == (2, 3)
    # row 0 is the bottom image row
    assert g.occupied.tolist() == [[False, False, True], [False, True, False]]
    assert g.unknown.tolist() == [[False, False, False], [False, False, True]]
    assert g.cell_size == 0.1 and g.origin == (1.0, 2.0)
    x, y = g.cell_to_world(0, 2)
    assert (x, y) == pytest.approx((1.25, 2.05))
    assert g.world_to_cell(1.25, 2.05) == (0, 2)


def test_p2_ascii_pgm_equals_p5(tmp_path):
    write_pgm(tmp_path / "a.pgm", IMG, ascii_=True)
    write_pgm(tmp_path / "b.pgm", IMG)
    a = load_ros_map(write_yaml(tmp_path / "a.yaml", "a.pgm"))
    b = load_ros_map(write_yaml(tmp_path / "b.yaml", "b.pgm"))
    assert np.array_equal(a.occupied, b.occupied) and np.array_equal(a.unknown, b.unknown)


def test_16bit_pgm(tmp_path):
    write_pgm(tmp_path / "m.pgm", (IMG / 255 * 65535).round(), maxval=65535)
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm"))
    assert g.n_occupied == 2 and g.n_unknown == 1 and g.n_free == 3


def test_a_16bit_pgm_with_a_trailing_byte_reads_like_the_8bit_one(tmp_path):
    write_pgm(tmp_path / "m.pgm", (IMG / 255 * 65535).round(), maxval=65535)
    (tmp_path / "m.pgm").write_bytes((tmp_path / "m.pgm").read_bytes() + b"\n")
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm"))
    assert g.n_occupied == 2 and g.n_unknown == 1 and g.n_free == 3


@pytest.mark.parametrize(("data", "have"), [(b"P5\n3 2\n255", 0), (b"P5\n3 2\n255\n\x00\x00", 2),
                                            (b"P5\n3 2\n65535\n" + bytes(11), 5)])
def test_a_cut_off_pgm_says_how_many_pixels_it_has(tmp_path, data, have):
    (tmp_path / "m.pgm").write_bytes(data)
    with pytest.raises(GasbenchError, match=rf"m\.pgm: PGM has {have} pixels, header says 3x2"):
        load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm"))


def test_negate_swaps_black_and_white(tmp_path):
    write_pgm(tmp_path / "m.pgm", np.array([[255, 0]]))
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm", negate=1))
    assert g.occupied.tolist() == [[True, False]] and g.free.tolist() == [[False, True]]


def test_threshold_comparisons_are_strict(tmp_path):
    # occ = (255 - v) / 255; pick v so that occ equals each threshold exactly
    occ_th, free_th = 0.6, 0.2
    v_occ, v_free = 255 * (1 - occ_th), 255 * (1 - free_th)
    assert v_occ == int(v_occ) and v_free == int(v_free)
    img = np.array([[v_occ, v_occ - 1, v_free, v_free + 1]])
    write_pgm(tmp_path / "m.pgm", img)
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm", occupied_thresh=occ_th, free_thresh=free_th))
    assert g.occupied.tolist() == [[False, True, False, False]]  # occ == thresh is not occupied
    assert g.free.tolist() == [[False, False, False, True]]      # occ == free thresh is not free


def test_raw_mode_reads_values(tmp_path):
    write_pgm(tmp_path / "m.pgm", np.array([[0, 100, 255, 50, 150]]))
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm", mode="raw"))
    assert g.free.tolist() == [[True, False, False, False, False]]
    assert g.occupied.tolist() == [[False, True, False, False, False]]
    assert g.unknown.tolist() == [[False, False, True, True, True]]  # 150 is no percentage
    # the thresholds are strict, also where 100 x threshold is not exact in floating point
    write_pgm(tmp_path / "t.pgm", np.array([[7, 29, 6, 30]]))
    g = load_ros_map(write_yaml(tmp_path / "t.yaml", "t.pgm", mode="raw", free_thresh=0.07, occupied_thresh=0.29))
    assert g.free.tolist() == [[False, False, True, False]] and g.occupied.tolist() == [[False, False, False, True]]


def test_trinary_png_averages_alpha_in_as_map_server(tmp_path):
    from PIL import Image

    # opaque grey 205: (3 * 205 + 255) / 4 = 217.5, occ = 0.147 < free_thresh 0.196: free
    rgba = np.array([[[205, 205, 205, 255], [0, 0, 0, 255], [254, 254, 254, 255]]], dtype=np.uint8)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "m.png")
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.png", free_thresh=0.196))
    assert g.free.tolist() == [[True, False, True]] and g.occupied.tolist() == [[False, True, False]]
    Image.fromarray(rgba[..., :3].copy(), "RGB").save(tmp_path / "rgb.png")  # no alpha: 205 is unknown
    g = load_ros_map(write_yaml(tmp_path / "rgb.yaml", "rgb.png", free_thresh=0.196))
    assert g.unknown.tolist() == [[True, False, False]]
    # grey + alpha (PIL mode LA) reads as the same RGBA: map_server sees R = G = B = grey
    Image.fromarray(rgba[..., [0, 3]].copy(), "LA").save(tmp_path / "la.png")
    g = load_ros_map(write_yaml(tmp_path / "la.yaml", "la.png", free_thresh=0.196))
    assert g.free.tolist() == [[True, False, True]] and g.occupied.tolist() == [[False, True, False]]


def test_palette_png_reads_colours_not_indices(tmp_path):
    from PIL import Image

    im = Image.new("P", (3, 1))
    im.putpalette([255, 255, 255, 0, 0, 0, 205, 205, 205] + [0] * (768 - 9))
    im.putdata([0, 1, 2])  # white, black, grey by palette index
    im.save(tmp_path / "m.png")
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.png"))
    assert g.free.tolist() == [[True, False, False]]
    assert g.occupied.tolist() == [[False, True, False]]
    assert g.unknown.tolist() == [[False, False, True]]


def test_scale_mode_png_alpha_is_unknown(tmp_path):
    from PIL import Image

    rgba = np.array([[[255, 255, 255, 255], [0, 0, 0, 255], [255, 255, 255, 0]]], dtype=np.uint8)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "m.png")
    g = load_ros_map(write_yaml(tmp_path / "m.yaml", "m.png", mode="scale"))
    assert g.free.tolist() == [[True, False, False]]
    assert g.occupied.tolist() == [[False, True, False]]
    assert g.unknown.tolist() == [[False, False, True]]


def test_png_trinary_matches_pgm(tmp_path):
    from PIL import Image

    Image.fromarray(IMG.astype(np.uint8), "L").save(tmp_path / "m.png")
    write_pgm(tmp_path / "m.pgm", IMG)
    a = load_ros_map(write_yaml(tmp_path / "a.yaml", "m.png"))
    b = load_ros_map(write_yaml(tmp_path / "b.yaml", "m.pgm"))
    assert np.array_equal(a.occupied, b.occupied) and np.array_equal(a.unknown, b.unknown)


def test_save_round_trip(tmp_path):
    g = random_map(17, 0.2, seed=3, cell_size=0.25)
    g = g.with_layers(unknown=np.eye(17, dtype=bool) & ~g.occupied)
    back = load_ros_map(save_ros_map(g, tmp_path, "grid"))
    assert np.array_equal(back.occupied, g.occupied) and np.array_equal(back.unknown, g.unknown)
    assert back.cell_size == g.cell_size and back.origin == g.origin


def test_resample_integer_ratio_any_rule():
    g = from_ascii("""
        ....??
        ....?#
        ......
        ......
    """, cell_size=0.1)
    r = resample(g, 0.2)
    assert r.shape == (2, 3)
    # top-right block has an occupied pixel, top-middle nothing, bottom all free
    assert r.occupied.tolist() == [[False, False, False], [False, False, True]]
    assert r.unknown.tolist() == [[False, False, False], [False, False, False]]
    g2 = from_ascii("....??\n....??\n......\n......", cell_size=0.1)
    assert resample(g2, 0.2).unknown.tolist() == [[False, False, False], [False, False, True]]


def test_resample_non_integer_ratio_is_conservative():
    # 5 pixels of 0.1 m -> cells of 0.25 m: cell 0 = px 0..2 (px 2 straddles), cell 1 = px 2..4
    g = from_ascii("..#..", cell_size=0.1)
    r = resample(g, 0.25)
    assert r.shape == (1, 2)
    assert r.occupied.tolist() == [[True, True]]
    g = from_ascii("...#.", cell_size=0.1)
    assert resample(g, 0.25).occupied.tolist() == [[False, True]]


def test_resample_below_resolution_is_an_error():
    with pytest.raises(GasbenchError, match="below the map resolution"):
        resample(from_ascii("..", cell_size=0.5), 0.25)


def test_ascii_round_trip_and_errors():
    text = "#.?\n..#"
    g = from_ascii(text)
    assert g.to_ascii() == text
    assert g.occupied[1, 0] and g.unknown[1, 2] and g.occupied[0, 2]
    with pytest.raises(GasbenchError, match="character 'x'"):
        from_ascii("..x")
    with pytest.raises(GasbenchError, match="line 2"):
        from_ascii("...\n..")


def test_random_map_fraction_seed_and_connectivity():
    a = random_map(40, 0.1, seed=5)
    b = random_map(40, 0.1, seed=5)
    c = random_map(40, 0.1, seed=6)
    assert a.n_occupied == 160
    assert np.array_equal(a.occupied, b.occupied) and not np.array_equal(a.occupied, c.occupied)
    assert a.free_components()[1] == 1


def test_three_by_three_unique_maps():
    maps = three_by_three_maps()
    assert set(maps) == {"corner", "edge", "centre"}
    assert all(m.n_occupied == 1 for m in maps.values())
    assert maps["centre"].occupied[1, 1]


@pytest.mark.parametrize(
    ("name", "shape", "res", "origin"),
    [("warehouse", (1674, 1006), 0.03, (-15.1, -25.0)), ("depot", (307, 604), 0.05, (0.0, 0.0))],
)
def test_real_maps_load_and_resample(shared_maps, name, shape, res, origin):
    g = load_ros_map(shared_maps / f"{name}.yaml")
    assert g.shape == shape and g.cell_size == res and g.origin == origin
    img = np.frombuffer((shared_maps / f"{name}.pgm").read_bytes()[-shape[0] * shape[1]:], np.uint8)
    meta = yaml.safe_load((shared_maps / f"{name}.yaml").read_text())
    occ = (255 - img.astype(int)) / 255
    # map_server: strict thresholds; depot's free_thresh 0.25 makes its grey (205) free
    assert g.n_occupied == int((occ > meta["occupied_thresh"]).sum()) == int((img == 0).sum())
    assert g.n_free == int((occ < meta["free_thresh"]).sum())
    assert g.n_unknown == img.size - g.n_free - g.n_occupied
    r = resample(g, 0.5)
    assert r.cell_size == 0.5
    assert r.shape == (int(np.ceil(shape[0] * res / 0.5 - 1e-9)), int(np.ceil(shape[1] * res / 0.5 - 1e-9)))
    # conservative: every planning cell holding an occupied pixel is occupied
    rows, cols = np.nonzero(g.occupied)
    x, y = g.cell_to_world(rows, cols)
    rr, cc = r.world_to_cell(x, y)
    assert r.occupied[rr, cc].all()
    assert 0 < r.n_free < r.shape[0] * r.shape[1]


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (None, r"map yaml: file not found: .*map\.yaml"),
        ("image: [unclosed", "malformed YAML"),
        ("image: m.pgm\nresolution: 0.1\n", "missing key 'origin'"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fancy\n", "mode 'fancy'"),
        ("image: m.pgm\nresolutoin: 0.1\norigin: [0, 0, 0]\n", "unknown key 'resolutoin' .did you mean 'resolution'"),
        ("image: nothere.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n",
         r"map\.yaml: image = 'nothere\.pgm': file not found: .*nothere\.pgm"),
        ("image: bad.png\nresolution: 0.1\norigin: [0, 0, 0]\n", "does not decode"),
        ("image: bad.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "not a PGM"),
        ("image: m.pgm\nresolution: 0.1\norigin: 5\n", r"origin = 5; expected \[x, y, yaw\]"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nresolution: 1\n", r"duplicate key 'resolution' \(line 4\)"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, north, 0]\n", "origin must be a number, got 'north'"),
        ("image: m.pgm\nresolution: .inf\norigin: [0, 0, 0]\n", "map.yaml: resolution must be finite, got inf"),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", r"resolution = -1 must be > 0"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: maybe\n", "negate = 'maybe'; expected 0 or 1"),
        ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nfree_thresh: low\n", "free_thresh must be a number"),
    ],
)
def test_bad_map_files(tmp_path, content, match):
    (tmp_path / "bad.png").write_bytes(b"not a png at all")
    (tmp_path / "bad.pgm").write_bytes(b"P9\n1 1\n255\n\x00")
    write_pgm(tmp_path / "m.pgm", IMG)
    path = tmp_path / "map.yaml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(GasbenchError, match=match):
        load_ros_map(path)


def test_keys_map_server_does_not_read_are_ignored_with_a_warning(tmp_path):
    write_pgm(tmp_path / "m.pgm", IMG)
    plain = load_ros_map(write_yaml(tmp_path / "plain.yaml", "m.pgm"))
    with pytest.warns(UserWarning, match=r"extra\.yaml: ignoring key\(s\) \['frame_id', 'saved_by'\], as map_server"):
        extra = load_ros_map(write_yaml(tmp_path / "extra.yaml", "m.pgm", saved_by="map_saver", frame_id="map"))
    assert extra.fingerprint() == plain.fingerprint()


def test_a_misspelt_map_key_is_an_error_not_a_default(tmp_path):
    # map_server would ignore free_tresh and use another threshold: not what was meant
    write_pgm(tmp_path / "m.pgm", IMG)
    with pytest.raises(GasbenchError, match=r"m\.yaml: unknown key 'free_tresh' \(did you mean 'free_thresh'\?\)"):
        meta = {"image": "m.pgm", "resolution": 0.1, "origin": [0.0, 0.0, 0.0], "free_tresh": 0.3}
        (tmp_path / "m.yaml").write_text(yaml.safe_dump(meta))
        load_ros_map(tmp_path / "m.yaml")
    # beside the key itself, a look-alike is just another extra key
    with pytest.warns(UserWarning, match=r"ignoring key\(s\) \['free_threshold'\]"):
        load_ros_map(write_yaml(tmp_path / "both.yaml", "m.pgm", free_threshold=0.3))


def test_a_rotated_map_is_refused_by_name(tmp_path):
    write_pgm(tmp_path / "m.pgm", IMG)
    with pytest.raises(GasbenchError, match=r"m\.yaml: rotated maps \(origin yaw 0\.5\) are not supported"):
        load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm", origin=[0.0, 0.0, 0.5]))
    # a map saver's round-off is no rotation
    assert load_ros_map(write_yaml(tmp_path / "r.yaml", "m.pgm", origin=[0.0, 0.0, 1e-7])).n_free == 3


@pytest.mark.parametrize(("img", "maxval", "ascii_", "match"), [
    (np.array([[-5, 254, 0]]), 255, True, r"a pixel is -5; pixels must be 0\.\.maxval \(255\)"),
    (np.array([[99999, 254, 0]]), 255, True, r"a pixel is 99999"),
    (np.array([[200, 100, 0]]), 100, False, r"a pixel is 200, above the header's maxval 100"),
])
def test_pgm_pixels_outside_0_to_maxval_are_errors(tmp_path, img, maxval, ascii_, match):
    write_pgm(tmp_path / "m.pgm", img, maxval=maxval, ascii_=ascii_)
    with pytest.raises(GasbenchError, match=match):
        load_ros_map(write_yaml(tmp_path / "m.yaml", "m.pgm"))


@pytest.mark.parametrize(("change", "match"), [
    ({"image": "null"}, r"image = None; expected the image file's name"),
    ({"image": "5"}, r"image = 5; expected"),
    ({"resolution": "true"}, r"resolution must be a number, got True"),
])
def test_map_yaml_values_of_the_wrong_type_name_their_key(tmp_path, change, match):
    write_pgm(tmp_path / "m.pgm", IMG)
    change = {"image": "m.pgm", **change}
    with pytest.raises(GasbenchError, match=match):
        load_ros_map(write_yaml(tmp_path / "m.yaml", change.pop("image"), **change))


def test_files_that_are_folders_or_not_text_are_named(tmp_path):
    write_pgm(tmp_path / "m.pgm", IMG)
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(GasbenchError, match=r"dir\.yaml: the map yaml is a folder, not a file"):
        load_ros_map(tmp_path / "dir.yaml")
    with pytest.raises(GasbenchError, match=r"m\.pgm: the map yaml is not UTF-8 text .*right file"):
        load_ros_map(tmp_path / "m.pgm")  # the image passed for its yaml
    (tmp_path / "img.pgm").mkdir()
    with pytest.raises(GasbenchError, match=r"img\.pgm: the PGM image is a folder"):
        load_ros_map(write_yaml(tmp_path / "n.yaml", "img.pgm"))


def test_cell_world_and_contains_conventions():
    """Row 0 is the bottom row, column 0 the left one; a cell's centre is half a cell in;
    a point on a cell's lower-left edge belongs to it; contains() is exactly the grid."""
    g = from_ascii("...\n...", cell_size=0.5, origin=(1.0, -2.0))  # 2 rows x 3 cols
    assert g.extent == (1.0, 2.5, -2.0, -1.0)  # x spans the 3 columns, y the 2 rows
    assert g.span_text() == "x 1..2.5 m and y -2..-1 m"
    x, y = g.cell_to_world(np.array([0, 1]), np.array([2, 0]))
    assert x.tolist() == [2.25, 1.25] and y.tolist() == [-1.75, -1.25]
    r, c = g.world_to_cell(np.array([1.0, 2.49, 0.99]), np.array([-2.0, -1.01, -1.5]))
    assert r.tolist() == [0, 1, 1] and c.tolist() == [0, 2, -1]
    rows, cols = np.meshgrid(np.arange(-1, 4), np.arange(-1, 5), indexing="ij")
    inside = (rows >= 0) & (rows < 2) & (cols >= 0) & (cols < 3)
    assert np.array_equal(g.contains(rows, cols), inside)


def test_free_components_are_four_connected():
    """A robot cannot squeeze between two obstacles touching at a corner: free cells that
    meet only diagonally are separate components (and random_map redraws such maps)."""
    g = from_ascii("""
        .#
        #.
    """)
    labels, n = g.free_components()
    assert n == 2 and labels[0, 1] != labels[1, 0] and labels[0, 0] == labels[1, 1] == 0


def test_occupied_wins_over_unknown_so_every_cell_is_in_exactly_one_layer():
    occ = np.array([[True, False], [False, False]])
    unk = np.array([[True, True], [False, False]])
    g = OccupancyGrid(occ, unk, 1.0)
    assert g.unknown.tolist() == [[False, True], [False, False]]
    assert (g.free.astype(int) + g.occupied + g.unknown == 1).all()
    assert (g.n_free, g.n_occupied, g.n_unknown) == (2, 1, 1)


def test_resample_keeps_a_partial_last_cell():
    """5 pixels of 0.1 m in cells of 0.2 m: the third cell covers the last pixel alone, so
    an obstacle there is not lost off the edge of the planning grid."""
    g = from_ascii("....#\n.....", cell_size=0.1)
    r = resample(g, 0.2)
    assert r.shape == (1, 3)
    assert r.occupied.tolist() == [[False, False, True]]
    assert r.extent[1] == pytest.approx(0.6)
