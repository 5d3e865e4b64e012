"""The seed paper reproduced: ``published`` (its settings and numbers, each once),
``evaluate`` (Sec. 5 end to end, our numbers beside the paper's), ``report``
(docs/results.md and results.json) and ``figures`` (Figs. 3, 5-13 from our code).
"""
