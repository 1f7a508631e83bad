<?xml version="1.0" encoding="UTF-8"?>
<!-- Only used by scripts/janusgraph.sh to fetch a JanusGraph server's jars from Maven Central
     (mvn dependency:copy-dependencies). Nothing is built from it. -->
<project xmlns="http://maven.apache.org/POM/4.0.0"
         xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
         xsi:schemaLocation="http://maven.apache.org/POM/4.0.0 http://maven.apache.org/xsd/maven-4.0.0.xsd">
  <modelVersion>4.0.0</modelVersion>
  <groupId>cpmem.dev</groupId>
  <artifactId>cpmem-janusgraph-server</artifactId>
  <version>1.1.0</version>
  <packaging>pom</packaging>

  <properties>
    <janusgraph.version>1.1.0</janusgraph.version>
    <tinkerpop.version>3.7.3</tinkerpop.version>
    <project.build.sourceEncoding>UTF-8</project.build.sourceEncoding>
  </properties>

  <!-- JanusGraph's own parent pom as a BOM: the library versions its distribution ships with
       (without it Maven's nearest-wins picks commons-lang3 3.12.0, too old for commons-text
       1.12.0, and the server dies with NoSuchMethodError Range.of while reading properties). -->
  <dependencyManagement>
    <dependencies>
      <dependency>
        <groupId>org.janusgraph</groupId>
        <artifactId>janusgraph</artifactId>
        <version>${janusgraph.version}</version>
        <type>pom</type>
        <scope>import</scope>
      </dependency>
    </dependencies>
  </dependencyManagement>

  <dependencies>
    <dependency>
      <groupId>org.janusgraph</groupId>
      <artifactId>janusgraph-server</artifactId>
      <version>${janusgraph.version}</version>
    </dependency>
    <dependency>
      <groupId>org.janusgraph</groupId>
      <artifactId>janusgraph-berkeleyje</artifactId>
      <version>${janusgraph.version}</version>
    </dependency>
    <!-- storage.backend=cql, for the Cassandra cluster of scripts/cluster.sh -->
    <dependency>
      <groupId>org.janusgraph</groupId>
      <artifactId>janusgraph-cql</artifactId>
      <version>${janusgraph.version}</version>
    </dependency>
    <dependency>
      <groupId>org.apache.tinkerpop</groupId>
      <artifactId>gremlin-groovy</artifactId>
      <version>${tinkerpop.version}</version>
    </dependency>
    <dependency>
      <groupId>org.apache.logging.log4j</groupId>
      <artifactId>log4j-slf4j-impl</artifactId>
      <!-- version from the BOM (2.23.1, SLF4J 1.7 binding: JanusGraph uses slf4j-api 1.7.36) -->
    </dependency>
    <dependency>
      <groupId>org.apache.logging.log4j</groupId>
      <artifactId>log4j-core</artifactId>
    </dependency>
  </dependencies>

  <build>
    <plugins>
      <plugin>
        <groupId>org.apache.maven.plugins</groupId>
        <artifactId>maven-dependency-plugin</artifactId>
        <version>3.6.1</version>
      </plugin>
    </plugins>
  </build>
</project>
