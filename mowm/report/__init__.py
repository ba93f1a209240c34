"""``mowm render-report``: the paper's Table 1 and Table 2 with our measured rows, and figures.

* :mod:`mowm.report.paper`: the paper's reported rows (``paper_results.yaml``, not measured).
* :mod:`mowm.report.collect`: our measured rows (``results.json`` / ``results.jsonl`` of every
  policy variant), mean and spread over seeds or chains.
* :mod:`mowm.report.runs`: the MLflow training run of each variant (link, metric history).
* :mod:`mowm.report.figures`: PNG figures and copies of the world models' strips.
* :mod:`mowm.report.render`: Jinja2 templates -> ``reports/<profile>/``, written atomically.
"""
