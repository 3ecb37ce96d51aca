/* The C fragment of a block: the contract between a block's C code (blocks/c/*.c, beside
   the Python blocks) and the diagram exporter (cosim/fmi/compose.py), which calls the
   fragments of the chosen blocks in the engine's evaluation order. The Python side of a
   fragment is cosim.fmi.cmodel.CBlock, returned by the block's c_code().

   A block type implements, under its own prefix, the functions its CBlock lists; they
   mirror the Python Block API (output, derivative, zero_crossings, on_event, update,
   next_time_event) with these arguments:
     n   the block's sizes, fixed when it is exported (CBlock.dims)
     p   its real parameters, flattened in CBlock.real_parameters order (SI units)
     ip  its integer parameters, then its modes (integer discrete states)
     t   time (s); x its continuous states; d its real discrete states
     u   its inputs concatenated in port order; y its outputs concatenated */
#ifndef COSIM_BLOCK_H
#define COSIM_BLOCK_H

#define BLOCK_ARGS const int *n, const double *p, const int *ip, double t, const double *x, \
                   const double *d, const double *u
#define BLOCK_EVENT_ARGS const int *n, const double *p, int *ip, double t, double *x, double *d, \
                         const double *u
#define BLOCK_PI 3.14159265358979323846

/* prefix_outputs(BLOCK_ARGS, double *y)         outputs (a sampled block: at its hits)
   prefix_derivatives(BLOCK_ARGS, double *dx)    time derivative of x
   prefix_zero_crossings(BLOCK_ARGS, double *z)  event indicators (a sign change is an event)
   int prefix_event(BLOCK_EVENT_ARGS)            at an event: may change x, d and the modes;
                                                 returns 1 | 2 as the modes | x changed
   prefix_update(BLOCK_ARGS but double *d)       a sampled block's next d at a hit (in place)
   prefix_initial(n, p, ip, double *x0, double *d0)       start values of x and d
   double prefix_next_event(n, p, ip, double t)  the next time event after t (INFINITY: none)
   prefix_jacobian(BLOCK_ARGS, double *A)        optional: the exact partials into the zeroed A of
                                                 (ny + nx) x (nx + nu), row-major, rows [y, dx],
                                                 columns [x, u] (the layout of the Python blocks'
                                                 Jacobian kernels), within the current modes; the
                                                 exporter chains them (cosim/fmi/compose.py) */

#endif
