"""World files: the packaged ones load; a missing field or bad value is named."""

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from ispace_sim.world import WORLD_NAMES, Shove, WorldError, load_world, parse_world

MINIMAL = {
    'workspace': {'width': 4.0, 'height': 3.0},
    'obstacles': [{'type': 'circle', 'center': [1.0, 1.0], 'radius': 0.2, 'color': 'red'}],
    'robots': [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0]}],
}


@pytest.mark.parametrize('name', WORLD_NAMES)
def test_packaged_worlds_load(name: str) -> None:
    world = load_world(name)
    # 4 m wide: 0.0125 m per pixel at the camera's 320 px; corridor's floor is 1.5 m deep
    assert world.width == 4.0 and world.height == (1.5 if name == 'corridor' else 3.0)
    assert world.robots[0].id == 'ugv0'


def test_default_and_cluttered_have_the_obstacles_the_issue_asks_for() -> None:
    default = load_world('default')
    assert {ob.kind for ob in default.obstacles} == {'circle', 'rectangle', 'polygon'}
    assert len({ob.color_bgr for ob in default.obstacles}) >= 4
    assert len(load_world('cluttered').obstacles) >= 10
    assert load_world('empty').obstacles == ()


def test_colours_are_rgb_in_the_file_and_bgr_in_memory() -> None:
    doc = yaml.safe_load(yaml.safe_dump(MINIMAL))
    doc['obstacles'][0]['color'] = [10, 20, 30]
    assert parse_world(doc).obstacles[0].color_bgr == (30, 20, 10)


def test_polygons_are_made_counter_clockwise() -> None:
    doc = yaml.safe_load(yaml.safe_dump(MINIMAL))
    doc['obstacles'] = [{'type': 'polygon', 'points': [[2, 2], [2, 3], [3, 2]], 'color': 'red'}]
    v = parse_world(doc).obstacles[0].vertices
    area = 0.5 * (np.dot(v[:, 0], np.roll(v[:, 1], -1)) - np.dot(v[:, 1], np.roll(v[:, 0], -1)))
    assert area > 0


@pytest.mark.parametrize(
    ('path', 'value', 'field'),
    [
        (('workspace', 'width'), None, 'workspace.width: missing'),
        (('workspace', 'height'), -1.0, 'workspace.height'),
        (('obstacles', 0, 'radius'), None, 'obstacles[0].radius: missing'),
        (('obstacles', 0, 'type'), 'blob', 'obstacles[0].type'),
        (('obstacles', 0, 'color'), 'plaid', 'obstacles[0].color'),
        (('robots', 0, 'start'), [9.0, 0.5, 0.0], 'robots[0].start'),
        (('robots', 0, 'id'), None, 'robots[0].id: missing'),
        (('robots', 0, 'wheel_radius'), 'big', 'robots[0].wheel_radius'),
        (('robots', 0, 'max_wheel_speed'), float('nan'), 'robots[0].max_wheel_speed'),
        (('robots', 0, 'wheel_radiuss'), 0.03, 'robots[0].wheel_radiuss: unknown field'),
        (('robots', 0, 'shoves'), [{'at': [9.0, 1.0], 'left': 0.1}], 'robots[0].shoves[0].at'),
        (('robots', 0, 'shoves'), [{'at': [1.0, 1.0], 'left': 1.5}],
         'robots[0].shoves[0].left'),
        (('robots', 0, 'shoves'), [{'at': [1.0, 1.0], 'left': 0.0}], 'moves nothing'),
        (('robots', 0, 'shoves'), [{'at': [1.0, 1.0]}], 'robots[0].shoves[0].left: missing'),
    ],
)
def test_bad_world_names_the_field(tmp_path: Path, path: tuple, value: object,
                                   field: str) -> None:
    doc = yaml.safe_load(yaml.safe_dump(MINIMAL))
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    file = tmp_path / 'bad.yaml'
    file.write_text(yaml.safe_dump(doc))
    with pytest.raises(WorldError, match=field.replace('[', r'\[').replace(']', r'\]')):
        load_world(file)


def test_unknown_world_name_lists_the_packaged_ones() -> None:
    with pytest.raises(WorldError, match='default'):
        load_world('atlantis')


def _two_robots(**second: object) -> dict[str, object]:
    doc = yaml.safe_load(yaml.safe_dump(MINIMAL))
    doc['robots'][0]['goal'] = [3.5, 2.5]
    doc['robots'].append({'id': 'ugv1', 'marker_id': 1, 'start': [3.5, 0.5, 0.0],
                          'goal': [0.5, 2.5], **second})
    return doc


@pytest.mark.parametrize(('change', 'words'), [
    ({'marker_id': 0}, ['robots[1].marker_id', 'ugv1', 'ugv0', 'marker 0']),
    ({'id': 'ugv0'}, ['robots[1].id', 'ugv0']),
    ({'start': [0.6, 0.55, 0.0]}, ['robots[1].start', 'ugv1 starts inside ugv0']),
    ({'start': [1.1, 1.0, 0.0]}, ['robots[1].start', 'ugv1 starts inside obstacles[0]',
                                  'circle']),
    ({'goal': [3.45, 2.45]}, ['robots[1].goal', 'ugv1', 'ugv0']),
])
def test_robots_that_cannot_all_run_are_refused(change: dict[str, object],
                                                words: list[str]) -> None:
    with pytest.raises(WorldError) as info:
        parse_world(_two_robots(**change))
    for word in words:
        assert word in str(info.value)


def test_a_start_inside_a_polygon_is_refused_and_one_beside_it_is_not() -> None:
    doc = yaml.safe_load(yaml.safe_dump(MINIMAL))
    doc['obstacles'] = [{'type': 'polygon', 'points': [[1, 1], [2, 1], [1.5, 2]],
                         'color': 'red'}]
    doc['robots'][0]['start'] = [1.5, 0.91, 0.0]  # body overlaps the bottom edge by 3 cm
    with pytest.raises(WorldError, match=r'robots\[0\].start: ugv0 starts inside obstacles\[0\]'):
        parse_world(doc)
    doc['robots'][0]['start'] = [1.5, 0.87, 0.0]  # 1 cm clear
    assert parse_world(doc).robots[0].start[1] == 0.87
    assert parse_world(_two_robots()).robots[1].id == 'ugv1'


def _camera_doc(**camera: object) -> dict:
    lens = {'width_px': 640, 'height_px': 480, 'position': [2.0, -0.3, 3.0],
            'look_at': [2.0, 1.5], 'fov_deg': 85.0}
    lens.update(camera)
    return {'workspace': {'width': 4.0, 'height': 3.0}, 'camera': lens,
            'obstacles': [{'type': 'circle', 'center': [1.0, 1.0], 'radius': 0.2,
                           'color': 'red', 'height': 0.5}],
            'robots': [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0], 'marker_height': 0.15}]}


def test_a_camera_section_gives_the_lens_and_the_sensor() -> None:
    world = parse_world(_camera_doc(distortion=[-0.2, 0.03, 0, 0, 0], noise=3, blur_px=0.8,
                                    vignetting=0.3, exposure_flicker=0.05, rate_hz=10))
    cam = world.camera
    assert cam is not None and cam.rate_hz == 10.0 and cam.noise == 3.0
    assert (cam.blur_px, cam.vignetting, cam.exposure_flicker) == (0.8, 0.3, 0.05)
    assert cam.model.distortion == (-0.2, 0.03, 0.0, 0.0, 0.0) and cam.model.distorted
    assert cam.model.tilt_deg == pytest.approx(np.degrees(np.arctan2(1.8, 3.0)))
    assert world.obstacles[0].height == 0.5 and world.robots[0].marker_height == 0.15
    plain = parse_world({'workspace': {'width': 4.0, 'height': 3.0}, 'obstacles': [
        {'type': 'rectangle', 'center': [1, 1], 'size': [0.2, 0.2], 'color': 'red'}],
        'robots': [{'id': 'ugv0', 'start': [0.5, 0.5, 0.0]}]})
    assert plain.camera is None  # the ideal top-down camera
    assert plain.obstacles[0].height == 0.2 and plain.robots[0].marker_height == 0.10


@pytest.mark.parametrize(('change', 'words'), [
    ({'fov_deg': 30.0}, 'is outside the image'),
    ({'position': [2.0, 1.5]}, 'camera.position: expected [x, y, z]'),
    ({'position': [2.0, 1.5, 0.1]}, 'camera.position: z 0.1 m'),
    ({'distortion': [0.1, 0.2]}, 'camera.distortion: expected [k1, k2, p1, p2, k3]'),
    ({'width_px': 8}, 'camera.width_px: 8 is not in [16, 4096]'),
    ({'vignetting': 1.5}, 'camera.vignetting'),
    ({'zoom': 2}, 'camera.zoom: unknown field'),
])
def test_a_bad_camera_section_is_refused_naming_the_field(change: dict, words: str) -> None:
    with pytest.raises(WorldError, match=re.escape(words)):
        parse_world(_camera_doc(**change))


def test_one_camera_and_a_camera_array_are_not_both_a_world_s() -> None:
    doc = _camera_doc()
    doc['cameras'] = {'grid': [1, 1]}
    with pytest.raises(WorldError, match='not both'):
        parse_world(doc)


def test_tags_tell_more_robots_apart_than_discs_and_need_the_pixels() -> None:
    robots = [{'id': f'ugv{k}', 'start': [0.4 + 0.6 * (k % 6), 0.5 + 1.5 * (k // 6), 0.0]}
              for k in range(12)]
    doc = {'workspace': {'width': 4.0, 'height': 3.0}, 'robots': robots}
    with pytest.raises(WorldError, match='12 robots, but markers discs tell at most 5 apart'):
        parse_world(doc)
    with pytest.raises(WorldError, match=r'gets 1\.9 px a module from the ideal 320 px wide'):
        parse_world({**doc, 'markers': 'aruco_4x4_50'})  # 0.192 m over 8 modules at 1.25 cm
    camera = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 1.5, 3.0],
              'look_at': [2.0, 1.5], 'fov_deg': 70.0}
    world = parse_world({**doc, 'markers': 'aruco_4x4_50', 'camera': camera})
    assert world.markers == 'aruco_4x4_50' and len(world.robots) == 12
    with pytest.raises(WorldError, match=r'markers: .* is not one of discs, aruco_4x4_50'):
        parse_world({**doc, 'markers': 'qr'})
    with pytest.raises(WorldError, match=r'robots\[0\].marker_id: 50 is not in 0..49'):
        parse_world({**doc, 'markers': 'aruco_4x4_50', 'camera': camera,
                     'robots': [dict(robots[0], marker_id=50)]})


def test_world_markers_carry_the_heights_and_the_marker_family() -> None:
    from builtin_interfaces.msg import Time
    from ispace_sim.world_msgs import markers_to_world, world_to_markers

    camera = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 1.5, 3.0],
              'look_at': [2.0, 1.5], 'fov_deg': 70.0}
    world = parse_world({'workspace': {'width': 4.0, 'height': 3.0}, 'markers': 'apriltag_36h11',
                         'camera': camera, 'obstacles': [
                             {'type': 'polygon', 'points': [[1, 1], [2, 1], [1.5, 2]],
                              'color': 'red', 'height': 0.7},
                             {'type': 'circle', 'center': [3, 2], 'radius': 0.2,
                              'color': 'blue', 'height': 0.05}],
                         'robots': [{'id': 'ugv0', 'marker_id': 40, 'start': [0.5, 0.5, 0.0],
                                     'marker_height': 0.2}]})
    back = markers_to_world(world_to_markers(world, Time()))
    assert back.markers == 'apriltag_36h11' and back.robots[0].marker_id == 40
    assert [o.height for o in back.obstacles] == pytest.approx([0.7, 0.05])
    assert back.robots[0].marker_height == pytest.approx(0.2)


def test_a_robot_s_shoves_are_read_in_order() -> None:
    doc = yaml.safe_load(yaml.safe_dump(MINIMAL))
    doc['robots'][0]['shoves'] = [{'at': [2.0, 1.5], 'left': -0.12}, {'at': [3, 2], 'left': 0.2}]
    robot = parse_world(doc).robots[0]
    assert robot.shoves == (Shove((2.0, 1.5), -0.12), Shove((3.0, 2.0), 0.2))
    assert parse_world(MINIMAL).robots[0].shoves == ()
