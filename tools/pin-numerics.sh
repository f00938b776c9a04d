# sourced by ./hil and tools/netns-exec (bash): pins the host-dependent numeric kernels.
#
# The same numbers on every host of this kind (issue 25 item 5): numpy picks its exp, log,
# power ... kernels by the CPU it finds, and their last bits differ. On an AVX-512 host
# (X86_V4) the diagnosis' shape fit of test_an_effect_of_another_shape_is_named... landed
# in another minimum (18 % of the gap removed, "unexplained") than on an AVX2 host (57 %,
# named, as on the AVX2 hosts of earlier CI runs); with the AVX-512 kernels disabled it is
# named here too. Disabling is safe where a feature is missing (numpy ignores it).
# OpenBLAS picks its kernels by CPU as well (OPENBLAS_CORETYPE would pin them); that case
# did not depend on them, and they are left to OpenBLAS.
export NPY_DISABLE_CPU_FEATURES=${NPY_DISABLE_CPU_FEATURES-"X86_V4 AVX512_ICL AVX512_SPR"}
