"""UCS-Net in a web browser: ``report.html`` for every run (:mod:`.html_report`) and the static
site of ``ucs-web`` that runs the portable graph with onnxruntime-web (:mod:`.site`).

Vendored JavaScript (three.js, onnxruntime-web) lives in ``vendor/``; see ``vendor/VENDORED.md``.
"""
