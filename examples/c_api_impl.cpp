// The one C++ file a C program using text2hoi/c_api.h links: the API's implementation.
#define T2H_C_API_IMPLEMENTATION
#include <text2hoi/c_api.h>
