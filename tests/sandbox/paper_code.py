"""Honest model-written code copied from the paper's appendix (GeoManip, ICML 2025).

Only the ``stage_?`` placeholders are replaced by stage numbers; ``DOOR`` defines the
``angle_degrees`` the paper's example leaves undefined. ``KNIFE_VERBATIM`` keeps the paper's
broken line ("knife\\n    _surface_heading") to check the syntax-error report.
These are strings: tests send them to the sandbox and never execute them in-process.
"""

GRASP = '''
### stage 1 sub-goal constraints
def stage_1_subgoal_constraint1():
  """constraints: <"grasp", "the body of the banana"> """
  return grasp("the body of the banana")
'''

RELEASE = '''
### stage 3 sub-goal constraints
def stage_3_subgoal_constraint1():
    """constraints: <"release"> """
    release()
    return
'''

CUCUMBER = '''
import numpy as np

### <stage constraints splitter> ###
### stage 2 sub-goal constraints
def stage_2_subgoal_constraint1():
    """constraints: <"sub-goal constraints", "the axis of the body of the cucumber", "the plane of the blade of the kitchen knife", "the axis of the body of the cucumber is perpendicular to the plane of the blade of the kitchen knife"> (for cutting cucumber)"""
    pc1 = get_point_cloud("the body of the cucumber", -1)
    pc2 = get_point_cloud("the blade of the kitchen knife", -1)

    # Calculate the axis of the the body of the cucumber (pc1)
    # Compute the covariance matrix of the points in the point cloud
    covariance_matrix_cucumber = np.cov(pc1.T)
    # Get the eigenvalues and eigenvectors of the covariance matrix
    eigenvalues_cucumber, eigenvectors_cucumber = np.linalg.eig(covariance_matrix_cucumber)
    # The eigenvector corresponding to the largest eigenvalue is the axis of the body of the cucumber
    cucumber_axis = eigenvectors_cucumber[:, np.argmax(eigenvalues_cucumber)]
    if cucumber_axis[np.argmax(np.abs(cucumber_axis))] < 0:
      cucumber_axis = -cucumber_axis

    # Calculate the normal vector of the plane of the blade of the kitchen knife (pc2)
    covariance_matrix_knife = np.cov(pc2.T)
    eigenvalues_knife, eigenvectors_knife = np.linalg.eig(covariance_matrix_knife)
    # The eigenvector corresponding to the smallest eigenvalue is the normal vector of the surface
    knife_surface_normal = eigenvectors_knife[:, np.argmin(eigenvalues_knife)]
    if knife_surface_normal[np.argmax(np.abs(knife_surface_normal))] < 0:
      knife_surface_normal = -knife_surface_normal

    # Normalize both vectors
    cucumber_axis = cucumber_axis / np.linalg.norm(cucumber_axis)
    knife_surface_normal = knife_surface_normal / np.linalg.norm(knife_surface_normal)

    # Compute the dot product between the cucumber axis and knife surface normal
    dot_product = np.dot(cucumber_axis, knife_surface_normal)

    # cucumber_axis perpendicular to knife surface is to be parallel to the knife surface normal
    cost = (1 - abs(dot_product)) * 5.

    return cost

def stage_2_subgoal_constraint2():
    """constraints: <"sub-goal constraints", "the center of the body of the cucumber", "the center of the body of the kitchen knife", "the center of the body of the cucumber is directly above the center of the body of the kitchen knife by 10cm"> (for cutting cucumber)"""
    pc1 = get_point_cloud("the body of the cucumber", -1)
    pc2 = get_point_cloud("the body of the kitchen knife", -1)

    # Compute the mean position of the body the cucumber and the body of the kitchen knife
    body_of_cucumber_center = np.mean(pc1, axis=0)
    body_of_knife_center = np.mean(pc2, axis=0)

    # Calculate the horizontal distance (x, y coordinates) between the centers
    horizontal_distance = np.linalg.norm(body_of_cucumber_center[:2] - body_of_knife_center[:2])

    # Calculate the center of the body of the knife center should be 20 cm above the center of the body of the cucumber
    vertical_distance = body_of_knife_center[2] - 0.1 - body_of_cucumber_center[2]

    cost = abs(vertical_distance) + horizontal_distance

    return cost
'''

KNIFE_VERBATIM = '''
def stage_2_subgoal_constraint3():
    """constraints: <"sub-goal constraints", "the heading direction of the blade of the knife", "the plane of the surface of the table", "the heading direction of the blade of the knife is parallel to the plane of the surface of the table"> (for cutting cucumber)"""
    pc1 = get_point_cloud("the blade of the knife", -1)
    pc2 = get_point_cloud("the surface of the table", -1)

    # Calculate the heading direction vector of the plane of the blade of the knife (pc1)
    covariance_matrix_knife = np.cov(pc2.T)
    eigenvalues_knife, eigenvectors_knife = np.linalg.eig(covariance_matrix_knife)
    # The eigenvector corresponding to the smallest eigenvalue is the normal vector of the surface
    knife_surface_heading = eigenvectors_knife[:, np.argmin(eigenvalues_knife)]
    if knife_surface_heading[np.argmax(np.abs(knife
    _surface_heading))] < 0:
      knife_surface_heading = -knife_surface_heading
    return abs(knife_surface_heading[0])
'''
KNIFE_VERBATIM_BROKEN_LINE = 12
"""The line the syntax error is reported on: the ``if`` whose bracket the broken name leaves open."""

DOOR = '''
angle_degrees = 60  # the paper's example leaves this undefined

def stage_2_subgoal_constraint1():
    """constraints: <"sub-goal constraints", "the plane of the surface of the door", "the axis of the hinge of the door", "the plane of the surface of the door rotate around the axis of the hinge of the door by 60 degrees"> (for opening the door)"""
    pc1 = get_point_cloud("the surface of the door", -1)
    pc1_previous = get_point_cloud("the surface of the door", -2)
    pc2 = get_point_cloud("the hinge of the door", -2)

    # Step 1: Normalize the axis of the hinge of the door (from pc2)
    covariance_matrix_door = np.cov(pc2.T)
    eigenvalues_door, eigenvectors_door = np.linalg.eig(covariance_matrix_door)
    door_axis = eigenvectors_door[:, np.argmax(eigenvalues_door)]
    door_axis = door_axis / np.linalg.norm(door_axis)  # Normalize the axis vector
    if door_axis[np.argmax(np.abs(door_axis))] < 0:
      door_axis= -door_axis

    # Step 2: Convert the angle from degrees to radians
    angle_radians = np.radians(angle_degrees)

    # Step 3: Compute the rotation matrix using Rodrigues' rotation formula
    K = np.array([[0, -door_axis[2], door_axis[1]],
                  [door_axis[2], 0, -door_axis[0]],
                  [-door_axis[1], door_axis[0], 0]])  # Skew-symmetric matrix for door_axis
    I = np.eye(3)  # Identity matrix
    rotation_matrix = I + np.sin(angle_radians) * K + (1 - np.cos(angle_radians)) * np.dot(K, K)

    # Step 4: Rotate each point in pc1
    rotated_pc1 = np.dot(pc1_previous - pc2.mean(0), rotation_matrix.T) + pc2.mean(0)  # Apply rotation matrix to each point

    # Step 5: compute the cost of how pc1 aligns with rotated_pc1.
    cost = np.linalg.norm(pc1 - rotated_pc1, axis=1).sum()
    return cost
'''

DOOR_VERBATIM_UNDEFINED = DOOR.replace(
    "angle_degrees = 60  # the paper's example leaves this undefined\n", ""
)

FIND_EDGES = '''
def segment_object(mask):
    """
    Find the edges of a binary mask using Canny edge detection.

    Parameters:
        mask (np.ndarray): Binary image (mask) with 1s representing the object and 0s representing the background.

    Returns:
        np.ndarray: Edge mask with 255 at the edges of the object and 0s elsewhere.
    """
    # Convert mask to uint8 if not already
    mask = (mask * 255).astype(np.uint8) if mask.max() == 1 else mask

    # Apply Canny edge detection
    edges = cv2.Canny(mask, 100, 200)

    # shift the edge down a little bit !
    edges = np.roll(edges, 3, axis=0)

    # Set the top rows to zero to prevent wrap-around artifacts
    edges[:3, :] = 0

    return edges
'''

HELPERS = '''
import numpy as np
import math

GAIN = 2.0 * math.pi / np.pi  # == 2
NAMES = ["the body of the cucumber", "the body of the kitchen knife"]

def _axis(pc):
    """Largest principal axis, sign-fixed."""
    w, v = np.linalg.eigh(np.cov(pc.T))
    a = v[:, np.argmax(w)]
    return a if a[np.argmax(np.abs(a))] >= 0 else -a

def stage_1_path_constraint1():
    pcs = [get_point_cloud(n, -1) for n in NAMES]
    centers = {n: pc.mean(0) for n, pc in zip(NAMES, pcs)}
    a, b = centers[NAMES[0]], centers[NAMES[1]]
    total = 0.0
    for i, (x, y) in enumerate(zip(a, b)):
        total += (x - y) ** 2
    label = f"{len(pcs)} parts"
    sq = lambda v: v * v
    cross = np.cross(_axis(pcs[0]), np.array([0.0, 0.0, 1.0]))
    try:
        inv = np.linalg.inv(np.eye(3))
    except np.linalg.LinAlgError:
        inv = None
    assert inv is not None and len(label) > 0
    return GAIN * math.sqrt(total) + 0 * sq(np.linalg.norm(cross)) + 0 * sum(x for x in range(3))
'''

DIRECTLY_BELOW = '''
def stage_1_subgoal_constraint1():
    """
    Measures the cost that point 2 is directly below point 1.
    """
    pc1 = get_point_cloud("point 1", -1)
    pc2 = get_point_cloud("point 2", -1)
    # Compute the center of mass (mean position) for point 1 and point 2
    point1_center = np.mean(pc1, axis=0)
    point2_center = np.mean(pc2, axis=0)

    # Calculate the horizontal distance (x, y coordinates) between the centers
    horizontal_distance = np.linalg.norm(point1_center[:2] - point2_center[:2])

    # Calculate the vertical distance (z coordinate) between the centers
    vertical_distance = point1_center[2] - point2_center[2]

    # If point 2 is not below point 1, add a large penalty to the cost
    if vertical_distance < 0:
        cost = abs(vertical_distance) + horizontal_distance + 1000  # Large penalty for incorrect vertical position
    else:
        cost = horizontal_distance

    return cost
'''
"""The appendix's "directly below" knowledge example, wrapped in a function."""

ORBIT_VERBATIM = '''
def stage_1_subgoal_constraint1():
    pc_previous = get_point_cloud("pc", -2)
    pc = get_point_cloud("pc", -1)
    object = get_point_cloud("object", -2) # use -2 to specify the previous object
    covariance_matrix = np.cov(object.T)
    eigenvalues, eigenvectors = np.linalg.eig(covariance_matrix)
    axis = eigenvectors[:, np.argmax(eigenvalues)]
    axis = axis / np.linalg.norm(axis, axis=-1)  # Normalize the axis vector
    # Step 3: Convert the angle from degrees to radians
    # Step 4: Compute the rotation matrix using Rodrigues' rotation formula
    # Step 5: Rotate each point in pc1 around object's center
    orbital_pc_center = np.dot(pc_previous.mean(0) - object.mean(0), rotation_matrix.T) + object.mean(0)
    orbital_pc = orbital_pc - pc_previous.mean(0) + orbital_pc_center
    cost = np.linalg.norm(rotated_pc - pc, axis=-1).sum()
    return cost
'''
"""The appendix's orbit example as printed: it uses ``rotation_matrix`` and ``rotated_pc``
without defining them (and ``object`` shadows a builtin name we refuse)."""

PATH_VERBATIM = '''
def stage_1_path_constraint1():
     pc_previous = get_point_cloud("pc", -2)
    pc = get_point_cloud("pc", -1)
    object = get_point_cloud("object", -2) # use -2 to specify the previous object
    distance_previous = np.linalg.norm(pc_previous.mean(0) - object.mean(0))
    distance = np.linalg.norm(pc.mean(0) - object.mean(0))
    cost = abs(distance_previous - distance)
    return cost
'''
"""The appendix's path-constraint example as printed: its first line is indented by five
spaces, the next by four."""
