"""ROS 2 messages without ROS: the standard .msg definitions and fixed-layout CDR encoding.

:data:`MSG_DEFINITIONS` holds each message's ``.msg`` text exactly as ROS 2 Jazzy defines it
(``ros2/common_interfaces``, ``ros2/geometry2`` for ``tf2_msgs``, ``ros2/rcl_interfaces`` for
``builtin_interfaces``), comments included.  :func:`complete_definition` concatenates a type
and every type it uses in the ``ros2msg`` schema encoding of rosbag2 and MCAP's ``ros2``
profile: the top-level text first, then each dependency after a line of 80 ``=`` and a line
``MSG: package/msg/Type``.

:class:`CdrLayout` writes one message in CDR (little endian, ``CDR_LE`` encapsulation; each
primitive aligned to its size counted from the end of the 4-byte encapsulation header), with
every float64 field left as a named block.  Most messages a flight needs have the same layout
at every sample (fixed names and array lengths), so :meth:`CdrLayout.fill` writes N messages
at once with numpy: the template repeated, stamps and float blocks copied in as columns.
Messages whose sequences change length from sample to sample (the world's contact points)
take one layout per distinct shape: :func:`fill_varying` fills each group of samples that
share one at once.
"""

from __future__ import annotations

import re
import struct

import numpy as np

WORLD_FRAME = "world"
"""The tf frame of the world W (ENU), the root of every flight's tree."""

MSG_DEFINITIONS = {
    "builtin_interfaces/msg/Time": """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
""",
    "std_msgs/msg/Header": """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
""",
    "std_msgs/msg/String": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
""",
    "std_msgs/msg/Float64MultiArray": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
""",
    "std_msgs/msg/MultiArrayLayout": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
""",
    "std_msgs/msg/MultiArrayDimension": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
""",
    "geometry_msgs/msg/Point": """\
# This contains the position of a point in free space
float64 x
float64 y
float64 z
""",
    "geometry_msgs/msg/PointStamped": """\
# This represents a Point with reference coordinate frame and timestamp

std_msgs/Header header
Point point
""",
    "geometry_msgs/msg/Quaternion": """\
# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
""",
    "geometry_msgs/msg/Vector3": """\
# This represents a vector in free space.

# This is semantically different than a point.
# A vector is always anchored at the origin.
# When a transform is applied to a vector, only the rotational component is applied.

float64 x
float64 y
float64 z
""",
    "geometry_msgs/msg/Pose": """\
# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
""",
    "geometry_msgs/msg/PoseStamped": """\
# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
""",
    "geometry_msgs/msg/PoseWithCovariance": """\
# This represents a pose in free space with uncertainty.

Pose pose

# Row-major representation of the 6x6 covariance matrix
# The orientation parameters use a fixed-axis representation.
# In order, the parameters are:
# (x, y, z, rotation about X axis, rotation about Y axis, rotation about Z axis)
float64[36] covariance
""",
    "geometry_msgs/msg/Twist": """\
# This expresses velocity in free space broken into its linear and angular parts.

Vector3  linear
Vector3  angular
""",
    "geometry_msgs/msg/TwistWithCovariance": """\
# This expresses velocity in free space with uncertainty.

Twist twist

# Row-major representation of the 6x6 covariance matrix
# The orientation parameters use a fixed-axis representation.
# In order, the parameters are:
# (x, y, z, rotation about X axis, rotation about Y axis, rotation about Z axis)
float64[36] covariance
""",
    "geometry_msgs/msg/Transform": """\
# This represents the transform between two coordinate frames in free space.

Vector3 translation
Quaternion rotation
""",
    "geometry_msgs/msg/TransformStamped": """\
# This expresses a transform from coordinate frame header.frame_id
# to the coordinate frame child_frame_id at the time of header.stamp
#
# This message is mostly used by the
# <a href="https://docs.ros.org/en/rolling/p/tf2/">tf2</a> package.
# See its documentation for more information.
#
# The child_frame_id is necessary in addition to the frame_id
# in the Header to communicate the full reference for the transform
# in a self contained message.

# The frame id in the header is used as the reference frame of this transform.
std_msgs/Header header

# The frame id of the child frame to which this transform points.
string child_frame_id

# Translation and rotation in 3-dimensions of child_frame_id from header.frame_id.
Transform transform
""",
    "geometry_msgs/msg/Wrench": """\
# This represents force in free space, separated into its linear and angular parts.

Vector3  force
Vector3  torque
""",
    "geometry_msgs/msg/WrenchStamped": """\
# A wrench with reference coordinate frame and timestamp

std_msgs/Header header
Wrench wrench
""",
    "sensor_msgs/msg/Imu": """\
# This is a message to hold data from an IMU (Inertial Measurement Unit)
#
# Accelerations should be in m/s^2 (not in g's), and rotational velocity should be in rad/sec
#
# If the covariance of the measurement is known, it should be filled in (if all you know is the
# variance of each measurement, e.g. from the datasheet, just put those along the diagonal)
# A covariance matrix of all zeros will be interpreted as "covariance unknown", and to use the
# data a covariance will have to be assumed or gotten from some other source
#
# If you have no estimate for one of the data elements (e.g. your IMU doesn't produce an
# orientation estimate), please set element 0 of the associated covariance matrix to -1
# If you are interpreting this message, please check for a value of -1 in the first element of each
# covariance matrix, and disregard the associated estimate.

std_msgs/Header header

geometry_msgs/Quaternion orientation
float64[9] orientation_covariance # Row major about x, y, z axes

geometry_msgs/Vector3 angular_velocity
float64[9] angular_velocity_covariance # Row major about x, y, z axes

geometry_msgs/Vector3 linear_acceleration
float64[9] linear_acceleration_covariance # Row major x, y z
""",
    "sensor_msgs/msg/JointState": """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
""",
    "nav_msgs/msg/Odometry": """\
# This represents an estimate of a position and velocity in free space.
# The pose in this message should be specified in the coordinate frame given by header.frame_id
# The twist in this message should be specified in the coordinate frame given by the child_frame_id

# Includes the frame id of the pose parent.
std_msgs/Header header

# Frame id the pose points to. The twist is in this coordinate frame.
string child_frame_id

# Estimated pose that is typically relative to a fixed world frame.
geometry_msgs/PoseWithCovariance pose

# Estimated linear and angular velocity relative to child_frame_id.
geometry_msgs/TwistWithCovariance twist
""",
    "tf2_msgs/msg/TFMessage": """\
geometry_msgs/TransformStamped[] transforms
""",
    "builtin_interfaces/msg/Duration": """\
# Duration defines a period between two time points.
# Messages of this datatype are of ROS Time following this design:
# https://design.ros2.org/articles/clock_and_time.html

# Seconds component, range is valid over any possible int32 value.
int32 sec

# Nanoseconds component in the range of [0, 1e9).
uint32 nanosec
""",
    "std_msgs/msg/ColorRGBA": """\
float32 r
float32 g
float32 b
float32 a
""",
    "sensor_msgs/msg/CompressedImage": """\
# This message contains a compressed image.

std_msgs/Header header # Header timestamp should be acquisition time of image
                             # Header frame_id should be optical frame of camera
                             # origin of frame should be optical center of cameara
                             # +x should point to the right in the image
                             # +y should point down in the image
                             # +z should point into to plane of the image

string format                # Specifies the format of the data
                             # Acceptable values differ by the image transport used:
                             # - compressed_image_transport:
                             #     ORIG_PIXFMT; CODEC compressed [COMPRESSED_PIXFMT]
                             #   where:
                             #   - ORIG_PIXFMT is pixel format of the raw image, i.e.
                             #     the content of sensor_msgs/Image/encoding with
                             #     values from include/sensor_msgs/image_encodings.h
                             #   - CODEC is one of [jpeg, png, tiff]
                             #   - COMPRESSED_PIXFMT is only appended for color images
                             #     and is the pixel format used by the compression
                             #     algorithm. Valid values for jpeg encoding are:
                             #     [bgr8, rgb8]. Valid values for png encoding are:
                             #     [bgr8, rgb8, bgr16, rgb16].
                             #   If the field is empty or does not correspond to the
                             #   above pattern, the image is treated as bgr8 or mono8
                             #   jpeg image (depending on the number of channels).
                             # - compressed_depth_image_transport:
                             #     ORIG_PIXFMT; compressedDepth CODEC
                             #   where:
                             #   - ORIG_PIXFMT is pixel format of the raw image, i.e.
                             #     the content of sensor_msgs/Image/encoding with
                             #     values from include/sensor_msgs/image_encodings.h
                             #     It is usually one of [16UC1, 32FC1].
                             #   - CODEC is one of [png, rvl]
                             #   If the field is empty or does not correspond to the
                             #   above pattern, the image is treated as png image.
                             # - Other image transports can store whatever values they
                             #   need for successful decoding of the image. Refer to
                             #   documentation of the other transports for details.

uint8[] data                 # Compressed image buffer
""",
    "visualization_msgs/msg/Marker": """\
# See:
#  - http://www.ros.org/wiki/rviz/DisplayTypes/Marker
#  - http://www.ros.org/wiki/rviz/Tutorials/Markers%3A%20Basic%20Shapes
#
# for more information on using this message with rviz.

int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12

int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3

# Header for timestamp and frame id.
std_msgs/Header header
# Namespace in which to place the object.
# Used in conjunction with id to create a unique name for the object.
string ns
# Object ID used in conjunction with the namespace for manipulating and deleting the object later.
int32 id
# Type of object.
int32 type
# Action to take; one of:
#  - 0 add/modify an object
#  - 1 (deprecated)
#  - 2 deletes an object (with the given ns and id)
#  - 3 deletes all objects (or those with the given ns if any)
int32 action
# Pose of the object with respect the frame_id specified in the header.
geometry_msgs/Pose pose
# Scale of the object; 1,1,1 means default (usually 1 meter square).
geometry_msgs/Vector3 scale
# Color of the object; in the range: [0.0-1.0]
std_msgs/ColorRGBA color
# How long the object should last before being automatically deleted.
# 0 indicates forever.
builtin_interfaces/Duration lifetime
# If this marker should be frame-locked, i.e. retransformed into its frame every timestep.
bool frame_locked

# Only used if the type specified has some use for them (eg. POINTS, LINE_STRIP, ARROW_STRIP, etc.)
geometry_msgs/Point[] points
# Only used if the type specified has some use for them (eg. POINTS, LINE_STRIP, etc.)
# The number of colors provided must either be 0 or equal to the number of points provided.
# NOTE: alpha is not yet used
std_msgs/ColorRGBA[] colors

# Texture resource is a special URI that can either reference a texture file in
# a format acceptable to (resource retriever)[https://docs.ros.org/en/rolling/p/resource_retriever/]
# or an embedded texture via a string matching the format:
#   "embedded://texture_name"
string texture_resource
# An image to be loaded into the rendering engine as the texture for this marker.
# This will be used iff texture_resource is set to embedded.
sensor_msgs/CompressedImage texture
# Location of each vertex within the texture; in the range: [0.0-1.0]
UVCoordinate[] uv_coordinates

# Only used for text markers
string text

# Only used for MESH_RESOURCE markers.
# Similar to texture_resource, mesh_resource uses resource retriever to load a mesh.
# Optionally, a mesh file can be sent in-message via the mesh_file field. If doing so,
# use the following format for mesh_resource:
#   "embedded://mesh_name"
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
""",
    "visualization_msgs/msg/MarkerArray": """\
Marker[] markers
""",
    "visualization_msgs/msg/MeshFile": """\
# Used to send raw mesh files.

# The filename is used for both debug purposes and to provide a file extension
# for whatever parser is used.
string filename

# This stores the raw text of the mesh file.
uint8[] data
""",
    "visualization_msgs/msg/UVCoordinate": """\
# Location of the pixel as a ratio of the width of a 2D texture.
# Values should be in range: [0.0-1.0].
float32 u
float32 v
""",
}
"""The .msg text of each message type used, by its full name (package/msg/Type)."""

PRIMITIVE_TYPES = frozenset((
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
))
DELIMITER = "=" * 80

_ARRAY_OR_BOUND = re.compile(r"(\[[^\]]*\]|<=\d+)+$")


def dependencies(name: str) -> list[str]:
    """The types (package/msg/Type) that the fields of ``name`` use, sorted, each once.

    Constants have primitive types only, so every non-primitive first token is a field's type;
    a type without a package is in ``name``'s package."""
    package = name.split("/")[0]
    found = set()
    for line in MSG_DEFINITIONS[name].splitlines():
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        field_type = _ARRAY_OR_BOUND.sub("", tokens[0])
        if field_type in PRIMITIVE_TYPES:
            continue
        pkg, _, type_name = field_type.rpartition("/")
        found.add(f"{pkg or package}/msg/{type_name}")
    return sorted(found)


def complete_definition(name: str) -> str:
    """``name``'s definition and, depth first, every dependency's, in rosbag2's ``ros2msg`` form."""
    parts, seen = [MSG_DEFINITIONS[name].rstrip("\n")], {name}

    def add(type_name):
        for dependency in dependencies(type_name):
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f"{DELIMITER}\nMSG: {dependency}\n{MSG_DEFINITIONS[dependency].rstrip(chr(10))}")
                add(dependency)

    add(name)
    return "\n".join(parts) + "\n"


def stamp_parts(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """builtin_interfaces/Time (sec int32, nanosec uint32) of times in integer nanoseconds."""
    sec, nanosec = np.divmod(np.asarray(t_ns, dtype=np.int64), 1_000_000_000)
    return sec.astype("<i4"), nanosec.astype("<u4")


class CdrLayout:
    """One CDR message, built field by field; float64 fields may be named blocks for :meth:`fill`.

    >>> layout = CdrLayout().header("world").float64s("p", 3)    # a geometry_msgs/PointStamped
    >>> rows = layout.fill(t_ns, p=p_W)                          # doctest: +SKIP
    """

    ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, options 0

    def __init__(self):
        self.buffer = bytearray(self.ENCAPSULATION)
        self.blocks: dict[str, tuple[int, int]] = {}
        self.stamps: list[int] = []

    def _align(self, size: int) -> None:
        self.buffer += bytes(-(len(self.buffer) - 4) % size)

    def uint32(self, value: int) -> "CdrLayout":
        self._align(4)
        self.buffer += struct.pack("<I", value)
        return self

    def int32(self, value: int) -> "CdrLayout":
        self._align(4)
        self.buffer += struct.pack("<i", value)
        return self

    def boolean(self, value: bool) -> "CdrLayout":
        self.buffer += b"\x01" if value else b"\x00"
        return self

    def float32s(self, values) -> "CdrLayout":
        """Consecutive fixed float32 fields (a std_msgs/ColorRGBA)."""
        self._align(4)
        self.buffer += np.asarray(values, dtype="<f4").reshape(-1).tobytes()
        return self

    def string(self, text: str) -> "CdrLayout":
        data = text.encode("utf-8")
        self.uint32(len(data) + 1)
        self.buffer += data + b"\0"
        return self

    def strings(self, texts) -> "CdrLayout":
        """A sequence of strings (``string[]``)."""
        texts = list(texts)
        self.uint32(len(texts))
        for text in texts:
            self.string(text)
        return self

    def stamp(self) -> "CdrLayout":
        """A builtin_interfaces/Time, filled per message by :meth:`fill`."""
        self._align(4)
        self.stamps.append(len(self.buffer))
        self.buffer += bytes(8)
        return self

    def header(self, frame_id: str) -> "CdrLayout":
        """A std_msgs/Header: the stamp (per message) and ``frame_id``."""
        return self.stamp().string(frame_id)

    def float64s(self, name: str | None, count: int, values=None) -> "CdrLayout":
        """``count`` consecutive float64 fields: a block ``name`` filled per message, or fixed ``values``."""
        self._align(8)
        if name is not None:
            self.blocks[name] = (len(self.buffer), count)
        values = np.zeros(count) if values is None else np.asarray(values, dtype=float).reshape(count)
        self.buffer += values.astype("<f8").tobytes()
        return self

    def float64_sequence(self, name: str | None, count: int, values=None, width: int = 1) -> "CdrLayout":
        """A sequence of ``count`` elements of ``width`` float64 each (its length, then one block of
        count x width): a ``float64[]``, or with width 3 a ``geometry_msgs/Point[]``."""
        self.uint32(count)
        return self.float64s(name, count * width, values) if count else self  # no block when empty

    def message(self) -> bytes:
        """The message as built (blocks and stamps as they are)."""
        return bytes(self.buffer)

    def fill(self, t_ns: np.ndarray, **blocks) -> np.ndarray:
        """N messages (N, size) uint8: the template with every stamp set to ``t_ns`` (N,) ns and
        each named block to its (N, count) values."""
        t_ns = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        n = len(t_ns)
        rows = np.empty((n, len(self.buffer)), dtype=np.uint8)
        rows[:] = np.frombuffer(bytes(self.buffer), dtype=np.uint8)
        if self.stamps:
            sec, nanosec = stamp_parts(t_ns)
            stamp = np.empty((n, 2), dtype="<u4")
            stamp[:, 0], stamp[:, 1] = sec.view("<u4"), nanosec
            stamp_bytes = stamp.view(np.uint8)
            for offset in self.stamps:
                rows[:, offset:offset + 8] = stamp_bytes
        missing = set(self.blocks) - set(blocks)
        if missing:
            raise ValueError(f"CdrLayout.fill: no values for {sorted(missing)}")
        for name, values in blocks.items():
            offset, count = self.blocks[name]
            column = np.ascontiguousarray(np.asarray(values, dtype="<f8").reshape(n, count))
            rows[:, offset:offset + 8 * count] = column.view(np.uint8)
        return rows


def fill_varying(keys, layout_of, t_ns, blocks_of) -> list[bytes]:
    """N messages whose layout depends on the sample: ``keys`` (N,) hashable, one per sample;
    ``layout_of(key)`` the :class:`CdrLayout` of that key; ``blocks_of(key, rows)`` the named
    blocks' values at the sample indices ``rows`` (as :meth:`CdrLayout.fill` takes them).
    Each distinct key is laid out once and its samples filled together; returns the payloads
    in sample order."""
    t_ns = np.asarray(t_ns, dtype=np.int64).reshape(-1)
    groups: dict = {}
    for index, key in enumerate(keys):
        groups.setdefault(key, []).append(index)
    payloads: list[bytes] = [b""] * len(t_ns)
    for key, rows in groups.items():
        rows = np.asarray(rows)
        for index, message in zip(rows.tolist(), layout_of(key).fill(t_ns[rows], **blocks_of(key, rows))):
            payloads[index] = message.tobytes()
    return payloads
