# Engine tests (include/nmpc): QP, integrator, RTI.
