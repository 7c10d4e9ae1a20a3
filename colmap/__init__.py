"""Photos and COLMAP projects in, depth maps back to COLMAP.

``ucs-colmap SOURCE --out SCAN`` turns a folder of photos (structure from motion with pycolmap,
or a two-view path of its own for a pair) or a COLMAP workspace into a scan in the published
(MVSNet) layout; :func:`~.dense_output.write_colmap_workspace` turns an ``ucs-run`` output back
into a COLMAP dense workspace that COLMAP's fusion reads.
"""
