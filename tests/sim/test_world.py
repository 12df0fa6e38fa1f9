import pybullet

from wbc.sim.scenes import Box
from wbc.sim.world import SCENE_GROUP, SCENE_LINKS_PER_BODY, World


def test_scene_boxes_sit_at_their_centres_and_name_themselves_in_contacts():
    """`set_boxes` builds the boxes as links of a few bodies (more boxes than one body takes, so two bodies here):
    a ray from above each box's centre hits the top face at the box's own height, and the (body, link) the hit names
    maps back to that box; a second layout replaces the first completely."""
    world = World()
    try:
        n = SCENE_LINKS_PER_BODY + 23
        boxes = tuple(Box((i * 0.5, 0.1 * (i % 3), 0.0), (i * 0.5 + 0.3, 0.1 * (i % 3) + 0.2, 0.2 + 0.01 * i),
                          "obstacle" if i % 2 else "wall") for i in range(n))
        for layout in (boxes, boxes[::-1][:7]):
            world.set_boxes(layout)
            c = world.client
            starts = [(b.center[0], b.center[1], 5.0) for b in layout]
            ends = [(b.center[0], b.center[1], -1.0) for b in layout]
            hits = c.rayTestBatch(starts, ends, 1, collisionFilterMask=SCENE_GROUP)
            for k, (box, hit) in enumerate(zip(layout, hits)):
                body, link, _, position = hit[0], hit[1], hit[2], hit[3]
                assert world.scene_box_index(body, link) == k
                assert abs(position[2] - box.hi[2]) < 1e-6
            # nothing else is left in the scene: a ray where the first layout's first box stood hits nothing now
            far = boxes[0].center
            if len(layout) < n:
                (hit,) = c.rayTestBatch([(far[0], far[1], 5.0)], [(far[0], far[1], -1.0)], 1,
                                        collisionFilterMask=SCENE_GROUP)
                assert hit[0] == -1
        assert world.scene_box_index(-5, 0) is None
        assert c.getNumBodies() == 1  # 7 boxes: one scene body (no robot was built in this world)
        body = c.getBodyUniqueId(0)
        assert c.getNumJoints(body) == 7
        assert all(c.getJointInfo(body, j)[2] == pybullet.JOINT_FIXED for j in range(7))
    finally:
        world.close()
