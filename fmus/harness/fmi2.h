/* The FMI 2.0 side of the host's adapter (fmi2.c, fmi2_fuzz.c): the typed function table. */
#ifndef CABLEPLATFORM_FMI2_H
#define CABLEPLATFORM_FMI2_H

#include "fmi2FunctionTypes.h"
#include "host.h"

#define FMI_PREFIX fmi2
#define FMI2_FUNCTIONS(X)                                                                      \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)        \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate)       \
    X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)      \
    X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)                   \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                      \
    X(GetDirectionalDerivative) X(EnterEventMode) X(NewDiscreteStates)                         \
    X(EnterContinuousTimeMode) X(CompletedIntegratorStep) X(SetTime) X(SetContinuousStates)    \
    X(GetDerivatives) X(GetEventIndicators) X(GetContinuousStates)                             \
    X(GetNominalsOfContinuousStates) X(SetRealInputDerivatives) X(GetRealOutputDerivatives)    \
    X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus)                  \
    X(GetBooleanStatus) X(GetStringStatus)

HOST_API(FMI2_FUNCTIONS); /* loaded by fmi_load */

void checked_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                    fmi2String category, fmi2String message, ...);

#endif
