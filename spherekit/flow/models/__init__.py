"""The flow models: the interface, the two drivers and the registered networks.

* `base` — `FlowModel`, `FlowOutput`; `registry` — `register_model`, `get_model`, `list_models`;
* `iterative` — `IterativeFlowModel`, the planar driver; `dual_view` — `DualViewFlowModel`, the PriOr driver;
* `raft`, `gma`, `skflow` — the planar networks; `prior_raft`, `prior_gma`, `prior_skflow` — their PriOr variants;
* `planar_on_sphere`, `adapters` — any planar network run on tangent images, cubemap faces or perspective views;
* `dis` — OpenCV's DIS (weight-free) on tangent images and on the wrapped panorama.
* `spherenet_raft`, `slof_raft` — comparison methods: SphereNet's encoders, SLOF's training recipe.
"""
