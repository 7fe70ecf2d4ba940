#include "engine/image.h"

namespace procbake {

const char* to_string(ColorSpace c)
{
    switch (c) {
        case ColorSpace::linear:
            return "linear";
        case ColorSpace::srgb:
            return "srgb";
        case ColorSpace::data:
            return "data";
    }
    return "unknown";  // only reachable through a cast of an out-of-range value
}

std::string to_string(const Image& img)
{
    return std::to_string(img.width) + "x" + std::to_string(img.height) + "x" + std::to_string(img.channels) + " " +
           to_string(img.colorspace);
}

}  // namespace procbake
