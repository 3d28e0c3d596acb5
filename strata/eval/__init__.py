"""Eval: figures of merit, always against a baseline — held-out views and lights (PSNR, SSIM, bytes), silhouette
reprojection and volume IoU of hulls, structure error of SfM, and the plots of them."""
