// Compiles Boost.Asio and Boost.Beast once for the whole project, so that the
// files that use them include only declarations (see common/CMakeLists.txt).
#include <boost/asio/impl/src.hpp>
#include <boost/beast/src.hpp>
#include <boost/asio/ssl/impl/src.hpp>
