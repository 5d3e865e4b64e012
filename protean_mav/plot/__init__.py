"""``protean-mav plot``: ``scene`` reads what to draw (a plan folder, a key, a path.geojson,
a track CSV) in local metres; ``draw`` draws it, with the look the paper's figures share.
"""
