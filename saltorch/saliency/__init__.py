"""The saliency maps (sections 3-4 and 6 of the paper): what a frame's pixels say about where the object is.

- :mod:`~saltorch.saliency.features`: the operators, one file a family; each takes a *field* (the colour image
  or the motion field), so one operator serves the static and the motion feature;
- :mod:`~saltorch.saliency.fusion`: the static and motion saliency stages, the feature registries and the
  adaptive fusion into one map;
- :mod:`~saltorch.saliency.detection`: the CRF detection of the salient object on the fused map;
- :mod:`~saltorch.saliency.models`: learned saliency networks that serve as one more map.

Nothing here knows of particles or tracks: :mod:`saltorch.tracking` reads these maps.
"""

__all__: list[str] = []
