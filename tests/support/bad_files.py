"""Files every loader must refuse with one clear message: name -> (bytes, message)."""

BAD_FILES = {
    "empty.ply": (b"", "file is empty"),
    "truncated.ply": (b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n"
                      b"property float y\nproperty float z\nend_header\n" + b"\0" * 40, "ply"),
    "nan.xyz": (b"0 0 0\n1 0 0\n0 1 0\nnan 0 1\n", "non-finite"),
    "three.xyz": (b"0 0 0\n1 0 0\n0 1 0\n", "at least 4"),
    "flat.xyz": (b"0 0 0\n1 0 0\n0 1 0\n1 1 0\n2 3 0\n", "coplanar"),
    "line.xyz": (b"0 0 0\n1 1 1\n2 2 2\n3 3 3\n", "collinear"),
    "same.xyz": (b"1 1 1\n1 1 1\n1 1 1\n1 1 1\n", "coincide"),
    "huge.xyz": (b"0 0 0\n1e13 0 0\n0 1 0\n0 0 1\n", "exceeds"),
    "text.xyz": (b"0 0 0\n1 0 zero\n", "not numeric"),
    "bad.npy": (b"\x93NUMPY garbage", "not a valid .npy"),
    "bad.pcd": (b"hello", "not a PCD"),
    "model.dae": (b"<xml/>", "unsupported format"),
    "bad_index.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n", "out of bounds"),
    "bad_index.ply": (b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                      b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                      b"end_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 9\n", "out of range"),
}
