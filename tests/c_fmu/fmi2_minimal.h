/* The FMI 2.0 C types (a subset of fmi2TypesPlatform.h / fmi2FunctionTypes.h) that the test
 * FMU (integrator.c) and the C-ABI fuzzer (tests/fuzz/fmi2_fuzz.c) share. The status and the
 * other enumerations are ints with named constants, so that the fuzzer can hold and check a
 * status that is not one of them. */
#ifndef FMI2_MINIMAL_H
#define FMI2_MINIMAL_H
#include <stddef.h>

#define FMI2_EXPORT __attribute__((visibility("default")))

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef int fmi2Status;
enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending };
typedef int fmi2Type;
enum { fmi2ModelExchange, fmi2CoSimulation };
typedef int fmi2StatusKind;
enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated };

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#endif
