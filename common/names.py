"""Names shared by the graphs, the output files and the tools that read them.

Stage ``s`` (0-based) writes ``<id>{STAGE_SUFFIXES[s]}.pfm`` per map: the last stage's maps carry
no suffix, since they are the result; the portable graph's outputs are named the same way
(``depth_stage1``, ``depth_stage2``, ``depth``).
"""

STAGE_SUFFIXES = ("_stage1", "_stage2", "")
MAPS = ("depth", "confidence", "interval")
