"""Child process of the bench: one reference view with one contender, then its peak RSS as JSON.

``python -m ucsnet_deploy.bench.memory CONTENDER EXPORT_DIR SCAN_DIR VIEWS THREADS CHECKPOINT WIDTHxHEIGHT PLANES``
(the bench's maximum size; PLANES as ``64,32,8``; the JSON also gives the processed image size).
"""

import json
import sys

from ucsnet_deploy.runtime.pipeline import Timer, Workspace, get_ops
from ucsnet_deploy.runtime.report import peak_rss_mb


def main(argv):
    contender, export_dir, scan_dir, views, threads, checkpoint, max_size, planes = argv
    from .bench import load_view, make_contender, runtime_view, torch_view

    from ucsnet_deploy.backends.export_dir import read_export

    view = load_view(scan_dir, int(views), read_export(export_dir).config,
                     max_size=tuple(int(x) for x in max_size.split("x")))
    if contender.startswith("pytorch"):
        import torch

        from ucsnet_deploy.common.config import UCSNetConfig
        from ucsnet_deploy.models import load_model

        torch.set_num_threads(int(threads))
        config = UCSNetConfig(planes=tuple(int(p) for p in planes.split(",")))
        torch_view(load_model(checkpoint, config), view, Timer(), contender)
    else:
        from ucsnet_deploy.custom_ops.fast import set_threads

        set_threads(int(threads))
        runtime_view(make_contender(contender, export_dir, int(threads)), get_ops("fast"), view, Timer(), Workspace())
    size = [int(view["images"].shape[3]), int(view["images"].shape[2])]
    print(json.dumps({"peak_rss_mb": peak_rss_mb(), "size": size}))


if __name__ == "__main__":
    main(sys.argv[1:])
