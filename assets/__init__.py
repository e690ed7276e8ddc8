"""Data only: the object catalog and the meshes generated from it (``vsgm-bench assets build``)."""
