#pragma once
// Test-side readers for the robots' description files (URDF, MuJoCo MJCF), written separately
// from the library so that the tests check the library's embedded chains against the files.
// A tiny XML reader (elements and attributes; comments, declarations and text are skipped) and
// a forward kinematics by Eigen::Isometry3d / AngleAxis, independent of lrft::sim's code.
#include <Eigen/Geometry>

#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace lrft::sim::testing {

struct XmlElement {
  std::string name;
  std::map<std::string, std::string> attributes;
  std::vector<std::unique_ptr<XmlElement>> children;
  XmlElement* parent = nullptr;

  [[nodiscard]] const XmlElement* child(const std::string& tag) const {
    for (const auto& c : children) {
      if (c->name == tag) return c.get();
    }
    return nullptr;
  }
  [[nodiscard]] std::string attribute(const std::string& key, const std::string& fallback = "") const {
    const auto it = attributes.find(key);
    return it == attributes.end() ? fallback : it->second;
  }
};

inline std::unique_ptr<XmlElement> parse_xml(const std::string& text) {
  auto root = std::make_unique<XmlElement>();
  root->name = "#document";
  XmlElement* current = root.get();
  std::size_t i = 0;
  while ((i = text.find('<', i)) != std::string::npos) {
    if (text.compare(i, 4, "<!--") == 0) {
      i = text.find("-->", i);
      if (i == std::string::npos) throw std::runtime_error("unterminated comment");
      i += 3;
      continue;
    }
    if (text.compare(i, 2, "<?") == 0 || text.compare(i, 2, "<!") == 0) {
      i = text.find('>', i) + 1;
      continue;
    }
    const std::size_t end = text.find('>', i);
    if (end == std::string::npos) throw std::runtime_error("unterminated tag");
    std::string tag = text.substr(i + 1, end - i - 1);
    i = end + 1;
    if (!tag.empty() && tag[0] == '/') {
      if (current->parent == nullptr) throw std::runtime_error("unbalanced closing tag");
      current = current->parent;
      continue;
    }
    const bool self_closing = !tag.empty() && tag.back() == '/';
    if (self_closing) tag.pop_back();
    auto element = std::make_unique<XmlElement>();
    std::size_t k = 0;
    while (k < tag.size() && !std::isspace(static_cast<unsigned char>(tag[k]))) ++k;
    element->name = tag.substr(0, k);
    while (k < tag.size()) {
      while (k < tag.size() && std::isspace(static_cast<unsigned char>(tag[k]))) ++k;
      const std::size_t eq = tag.find('=', k);
      if (eq == std::string::npos) break;
      std::string key = tag.substr(k, eq - k);
      while (!key.empty() && std::isspace(static_cast<unsigned char>(key.back()))) key.pop_back();
      const std::size_t q1 = tag.find_first_of("\"'", eq);
      const std::size_t q2 = tag.find(tag[q1], q1 + 1);
      element->attributes[key] = tag.substr(q1 + 1, q2 - q1 - 1);
      k = q2 + 1;
    }
    element->parent = current;
    XmlElement* raw = element.get();
    current->children.push_back(std::move(element));
    if (!self_closing) current = raw;
  }
  return root;
}

inline std::unique_ptr<XmlElement> read_xml(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return parse_xml(buffer.str());
}

inline std::vector<double> numbers(const std::string& text) {
  std::istringstream in(text);
  std::vector<double> out;
  double v = 0;
  while (in >> v) out.push_back(v);
  return out;
}

inline Eigen::Vector3d vec3(const std::string& text, Eigen::Vector3d fallback = Eigen::Vector3d::Zero()) {
  const auto v = numbers(text);
  if (v.empty()) return fallback;
  if (v.size() != 3) throw std::runtime_error("expected 3 numbers: '" + text + "'");
  return {v[0], v[1], v[2]};
}

// One joint on the path from the base link to the tool link, as the file states it.
struct FileJoint {
  std::string name, type, parent, child;
  Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitX();
  double lower = 0, upper = 0, velocity = 0;
  bool has_limits = false;
};

// The URDF joints from base_link to tool_link, in order (walking child -> parent links).
inline std::vector<FileJoint> urdf_chain(const std::string& path, const std::string& base_link,
                                         const std::string& tool_link) {
  const auto document = read_xml(path);
  const XmlElement* robot = document->child("robot");
  if (robot == nullptr) throw std::runtime_error(path + ": no <robot>");
  std::map<std::string, FileJoint> by_child;
  for (const auto& element : robot->children) {
    if (element->name != "joint") continue;
    FileJoint joint;
    joint.name = element->attribute("name");
    joint.type = element->attribute("type");
    joint.parent = element->child("parent")->attribute("link");
    joint.child = element->child("child")->attribute("link");
    if (const auto* origin = element->child("origin")) {
      const Eigen::Vector3d xyz = vec3(origin->attribute("xyz"));
      const Eigen::Vector3d rpy = vec3(origin->attribute("rpy"));
      joint.origin = Eigen::Translation3d(xyz) * Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
                     Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
                     Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX());
    }
    if (const auto* axis = element->child("axis")) joint.axis = vec3(axis->attribute("xyz")).normalized();
    if (const auto* limit = element->child("limit")) {
      joint.has_limits = true;
      joint.lower = std::stod(limit->attribute("lower", "0"));
      joint.upper = std::stod(limit->attribute("upper", "0"));
      joint.velocity = std::stod(limit->attribute("velocity", "0"));
    }
    by_child[joint.child] = joint;
  }
  std::vector<FileJoint> chain;
  std::string link = tool_link;
  while (link != base_link) {
    const auto it = by_child.find(link);
    if (it == by_child.end()) throw std::runtime_error(path + ": no joint with child " + link);
    chain.insert(chain.begin(), it->second);
    link = it->second.parent;
  }
  return chain;
}

inline const XmlElement* find_body(const XmlElement& element, const std::string& name) {
  if (element.name == "body" && element.attribute("name") == name) return &element;
  for (const auto& c : element.children) {
    if (const auto* found = find_body(*c, name)) return found;
  }
  return nullptr;
}

// The MJCF bodies from `base_body` (exclusive) to `tip_body` (inclusive) as joints: body
// pos/quat (w x y z, normalised as MuJoCo does) and the body's hinge joint, if any.
inline void mjcf_chain(const std::string& path, const std::string& base_body, const std::string& tip_body,
                       std::vector<FileJoint>& chain) {
  const auto document = read_xml(path);
  const XmlElement* tip = find_body(*document, tip_body);
  if (tip == nullptr) throw std::runtime_error(path + ": no body " + tip_body);
  std::vector<FileJoint> part;
  for (const XmlElement* body = tip; body != nullptr && body->attribute("name") != base_body;
       body = body->parent) {
    if (body->name != "body") {
      if (base_body.empty()) break;
      throw std::runtime_error(path + ": body " + base_body + " is not an ancestor of " + tip_body);
    }
    FileJoint joint;
    joint.child = body->attribute("name");
    joint.parent = body->parent->attribute("name");
    const Eigen::Vector3d pos = vec3(body->attribute("pos"));
    Eigen::Quaterniond quat = Eigen::Quaterniond::Identity();
    if (const auto q = numbers(body->attribute("quat")); q.size() == 4) {
      quat = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized();
    }
    joint.origin = Eigen::Translation3d(pos) * quat;
    joint.type = "fixed";
    if (const auto* hinge = body->child("joint")) {
      joint.name = hinge->attribute("name");
      joint.type = hinge->attribute("type", "hinge") == "hinge" ? "revolute" : hinge->attribute("type");
      joint.axis = vec3(hinge->attribute("axis"), Eigen::Vector3d::UnitZ()).normalized();
      const auto range = numbers(hinge->attribute("range"));
      if (range.size() == 2) {
        joint.has_limits = true;
        joint.lower = range[0];
        joint.upper = range[1];
      }
    }
    part.insert(part.begin(), joint);
  }
  chain.insert(chain.end(), part.begin(), part.end());
}

// Frames of every chain child link by the file's joints: frame(child) = frame(parent) * origin *
// motion(q); q has one entry per non-fixed joint.
inline std::vector<Eigen::Isometry3d> file_fk(const std::vector<FileJoint>& chain, const std::vector<double>& q) {
  std::vector<Eigen::Isometry3d> frames;
  Eigen::Isometry3d frame = Eigen::Isometry3d::Identity();
  std::size_t k = 0;
  for (const auto& joint : chain) {
    frame = frame * joint.origin;
    if (joint.type == "revolute" || joint.type == "continuous") {
      frame = frame * Eigen::AngleAxisd(q.at(k++), joint.axis);
    } else if (joint.type == "prismatic") {
      frame = frame * Eigen::Translation3d(q.at(k++) * joint.axis);
    }
    frames.push_back(frame);
  }
  return frames;
}

}  // namespace lrft::sim::testing
