"""irm_nav: TD3 with an intrinsic reward mechanism for P3DX lidar navigation in MJX."""
